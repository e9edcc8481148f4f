"""Tests of millAnimate.py on small hand-made result folders and on a real
millRun.py run (headless, fast)."""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import matplotlib.image  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

import mill  # noqa: E402
import millAnimate  # noqa: E402
import millRun  # noqa: E402
from conftest import MESHES, MILL_MESH, load_frames  # noqa: E402

N_GRAINS = 20
HALF = 0.05


def square_segments(half=HALF):
    c = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    return np.stack([c, np.roll(c, -1, axis=0)], axis=1)       # (4, 2, 2)


# The two species of a hand-made two-species folder: RMIN, RMAX (m),
# density (kg/m^3), fraction; grain i is of species i % 2.
TWO_SPECIES = np.array([[3e-3, 5e-3, 1000.0, 0.5], [1.5e-3, 2.5e-3, 2000.0, 0.5]])


def write_meta(folder, omega=0.5, grid=True, two_species=False):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    if two_species:
        species = np.arange(N_GRAINS) % 2
        low, high, density = TWO_SPECIES[species, 0], TWO_SPECIES[species, 1], \
            TWO_SPECIES[species, 2]
        spec, layout = TWO_SPECIES, "layered"
    else:
        species = np.zeros(N_GRAINS, dtype=int)
        low, high, density = 3e-3, 5e-3, np.full(N_GRAINS, 1000.0)
        spec, layout = np.array([[3e-3, 5e-3, 1000.0, 1.0]]), "mixed"
    radius = rng.uniform(low, high, N_GRAINS)
    g = np.array([[x, y] for y in (-0.025, 0.025) for x in (-0.025, 0.025)]) if grid \
        else np.zeros((0, 2))
    mill.write_meta(folder, dict(
        format_version=mill.FORMAT_VERSION, segments=square_segments(), radius=radius,
        mass=density * np.pi * radius ** 2, density=1000.0,
        param=np.array([1e5, 1.0, 1e5, 1.0, 0.5]), dt=1e-5, contact_time=3e-4, omega=omega,
        rotate_boundary=True, gravity=np.array([0.0, -9.81]), grid=g, stress_radius=0.02,
        mesh="box.msh", frame_interval=0.01, species=species, species_spec=spec,
        layout=layout))
    return radius


def species_observables(k, two_species):
    """The SPECIES_OBSERVABLES of hand-made frame ``k``: with one species
    the mixing and segregation indices and species 1's centre are NaN."""
    nan = math.nan
    if not two_species:
        return dict(mixing_index=nan, mixing_left_out=0.0, segregation_index=nan,
                    com0_x=0.01, com0_y=-0.02, com1_x=nan, com1_y=nan)
    return dict(mixing_index=0.05 + 0.45 * k, mixing_left_out=0.1,
                segregation_index=0.4 - 0.15 * k, com0_x=0.01, com0_y=-0.025,
                com1_x=0.012, com1_y=-0.015)


def write_frame(folder, k, omega=0.5, two_species=False):
    rng = np.random.default_rng(10 + k)
    t = 0.01 * k
    x = np.stack(np.meshgrid(np.linspace(-0.04, 0.04, 5), np.linspace(-0.04, 0.0, 4)),
                 axis=-1).reshape(-1, 2) + rng.normal(0, 1e-3, (N_GRAINS, 2))
    v = rng.normal(0, 0.05, (N_GRAINS, 2))
    w = rng.normal(0, 5.0, N_GRAINS)
    stress = np.zeros((4, 2, 2))
    stress[:, 0, 0] = [100.0 * (k + 1), 200, 300, 400]
    stress[:, 1, 1] = [150.0, 250, 350, 450]
    stress[:, 0, 1] = stress[:, 1, 0] = [10.0, -20, 30, -40]
    q = 30 + k
    mill.write_frame(folder, k, dict(
        time=t, step=1000 * k, x=x, v=v, w=w,
        segments=mill.rotate_points(square_segments(), omega * t),
        force=np.zeros((N_GRAINS, 2)), torque=np.zeros(N_GRAINS), n_contacts=q,
        contact_kind=np.zeros(q, dtype=int), contact_i=np.zeros(q, dtype=int),
        contact_j=np.ones(q, dtype=int), contact_dt=np.zeros(q), stress=stress,
        kinetic_energy=0.5 * np.sum(v ** 2), rotational_energy=0.01 * k,
        potential_energy=1.0, elastic_energy=0.1, dissipated_energy=0.2 * k,
        max_overlap=0.01, motor_torque=0.1 + 0.01 * k, power=omega * (0.1 + 0.01 * k),
        com_x=0.01, com_y=-0.02, angle_com=26.6, angle_surface=math.nan if k == 0 else 30.0,
        free_flight=0.05, co_rotating=0.5, **species_observables(k, two_species)))


@pytest.fixture
def result(tmp_path):
    """A fake result folder: 20 grains, a square of 4 walls, 3 frames, 2x2 grid."""
    folder = tmp_path / "result"
    write_meta(folder)
    for k in range(3):
        write_frame(folder, k)
    return folder


def assert_not_blank(png):
    img = matplotlib.image.imread(png)
    assert img.ndim == 3 and img.shape[0] > 50 and img.shape[1] > 50
    assert img[..., :3].std() > 0.05
    colours = np.unique(img[..., :3].reshape(-1, 3), axis=0)
    assert len(colours) >= 2


def test_png_frame(result, tmp_path, capsys):
    out = tmp_path / "frame.png"
    assert millAnimate.main([str(result), "--png", str(out), "--dpi", "50"]) == 0
    assert out.is_file()
    assert_not_blank(out)
    assert "t = 0.020 s" in capsys.readouterr().err      # default: the last frame


@pytest.mark.parametrize("extra", [["--color", "spin", "--stress", "shear", "--frame", "0"],
                                   ["--stress", "pressure", "--plot"]])
def test_png_options(result, tmp_path, extra):
    out = tmp_path / "opt.png"
    assert millAnimate.main([str(result), "--png", str(out), "--dpi", "50"] + extra) == 0
    assert_not_blank(out)
    if "--plot" in extra:
        assert_not_blank(tmp_path / "opt_plot.png")


def test_save_gif(result, tmp_path):
    out = tmp_path / "anim.gif"
    assert millAnimate.main([str(result), "--save", str(out), "--dpi", "40",
                             "--fps", "5", "--plot"]) == 0
    assert out.read_bytes()[:4] == b"GIF8"
    with Image.open(out) as im:
        assert im.n_frames == 3
    assert_not_blank(tmp_path / "anim_plot.png")


def test_save_every(result, tmp_path):
    out = tmp_path / "every.gif"
    assert millAnimate.main([str(result), "--save", str(out), "--dpi", "30",
                             "--every", "2"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 2                          # frames 0 and 2


def test_mp4_without_ffmpeg(result, tmp_path, capsys, monkeypatch):
    from matplotlib import animation
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.raises(SystemExit) as exc:
        millAnimate.main([str(result), "--save", str(tmp_path / "a.mp4")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "ffmpeg is missing" in err and ".gif" in err


def expect_error(argv, capsys, *words):
    with pytest.raises(SystemExit) as exc:
        millAnimate.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err
    return err


def test_missing_folder(tmp_path, capsys):
    expect_error([str(tmp_path / "nope"), "--png", str(tmp_path / "a.png")], capsys,
                 "does not exist", "nope")


def test_folder_without_meta(tmp_path, capsys):
    expect_error([str(tmp_path), "--png", str(tmp_path / "a.png")], capsys, "meta.npz")


def test_no_frames(tmp_path, capsys):
    folder = tmp_path / "empty"
    write_meta(folder)
    (folder / ".frame_00000.npz.tmp").write_bytes(b"half")   # being written: ignored
    expect_error([str(folder), "--png", str(tmp_path / "a.png")], capsys, "no frames")
    expect_error([str(folder), "--save", str(tmp_path / "a.gif")], capsys, "no frames")


def test_wrong_format_version(tmp_path, capsys):
    folder = tmp_path / "v3"
    write_meta(folder)
    write_frame(folder, 0)
    with np.load(folder / "meta.npz") as m:
        np.savez(folder / "meta.npz", **dict({k: m[k] for k in m.files},
                                             format_version=mill.FORMAT_VERSION + 1))
    expect_error([str(folder), "--png", str(tmp_path / "a.png")], capsys,
                 f"format_version {mill.FORMAT_VERSION + 1}")


def test_corrupt_frame_skipped(result, tmp_path, capsys):
    data = (result / "frame_00001.npz").read_bytes()
    (result / "frame_00001.npz").write_bytes(data[: len(data) // 2])
    out = tmp_path / "skip.gif"
    assert millAnimate.main([str(result), "--save", str(out), "--dpi", "30"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "frame_00001.npz" in err
    with Image.open(out) as im:
        assert im.n_frames == 2
    # Asking for exactly that frame is an error naming it.
    expect_error([str(result), "--png", str(tmp_path / "a.png"), "--frame", "1"], capsys,
                 "frame_00001.npz")


def test_only_corrupt_frames(tmp_path, capsys):
    folder = tmp_path / "bad"
    write_meta(folder)
    (folder / "frame_00000.npz").write_bytes(b"PK\x03\x04 not really a zip")
    err = expect_error([str(folder), "--png", str(tmp_path / "a.png")], capsys,
                       "no readable frame")
    assert "frame_00000.npz" in err                      # the warning names it


def test_bad_shape_frame(result, tmp_path, capsys):
    with np.load(result / "frame_00002.npz") as f:
        np.savez(result / "frame_00003.npz", **dict({k: f[k] for k in f.files},
                                                    x=np.zeros((5, 2))))
    expect_error([str(result), "--png", str(tmp_path / "a.png"), "--frame", "-1"], capsys,
                 "frame_00003.npz", "x has shape (5, 2)", "n = 20 as in meta.npz")


def test_frame_lacking_a_key_is_an_error_naming_it(result, tmp_path, capsys):
    with np.load(result / "frame_00002.npz") as f:
        np.savez(result / "frame_00002.npz", **{k: f[k] for k in f.files if k != "segments"})
    expect_error([str(result), "--png", str(tmp_path / "a.png"), "--frame", "2"], capsys,
                 "frame_00002.npz", "lacks segments")


def test_follower_picks_up_new_frames(tmp_path):
    folder = tmp_path / "live"
    write_meta(folder)
    write_frame(folder, 0)
    write_frame(folder, 1)
    meta = mill.read_meta(folder)
    now = [0.0]
    follower = millAnimate.FrameFollower(folder, meta, wait=3.0, poll=0.5,
                                         clock=lambda: now[0])
    it = iter(follower)
    assert [next(it)["number"], next(it)["number"]] == [0, 1]
    assert next(it) is None                              # waiting for more
    now[0] += 1.0
    write_frame(folder, 2)                               # millRun.py writes on
    assert next(it)["number"] == 2
    assert next(it) is None
    now[0] += 3.5                                        # nothing new for > wait
    with pytest.raises(StopIteration):
        next(it)


def test_follower_loop(result):
    meta = mill.read_meta(result)
    follower = millAnimate.FrameFollower(result, meta, wait=0.0, loop=True)
    numbers = []
    for frame in follower:
        numbers.append(frame["number"])
        if len(numbers) == 5:
            break
    assert numbers == [0, 1, 2, 0, 1]


def test_stress_field():
    s = np.array([[[3.0, 1.0], [1.0, 1.0]]])
    assert millAnimate.stress_field(s, "pressure") == pytest.approx([2.0])
    assert millAnimate.stress_field(s, "shear") == pytest.approx([np.sqrt(2.0)])


def test_unwritable_output(result, tmp_path, capsys):
    expect_error([str(result), "--png", str(tmp_path / "no" / "such" / "a.png")], capsys,
                 "cannot write")


def test_show_follows_live_run(result, monkeypatch):
    """The on-screen path: frames (also one written during playback) reach
    the update callback, the energy curves grow, then playback stops."""
    import matplotlib.animation
    import matplotlib.pyplot as plt

    played, energy = [], []

    class FakeAnimation:
        def __init__(self, fig, func, frames, **kwargs):
            self.func, self.frames = func, frames

    def fake_show():
        for item in anim_box[0].frames:
            if item is None:
                if not (result / "frame_00003.npz").exists():
                    write_frame(result, 3)           # millRun.py writes on
                continue
            anim_box[0].func(item)
            played.append(item["number"])
        energy.extend(plt.figure(plt.get_fignums()[-1]).axes[1].lines[0].get_xdata())

    anim_box = []
    monkeypatch.setattr(millAnimate, "_check_display", lambda: None)
    monkeypatch.setattr(matplotlib.animation, "FuncAnimation",
                        lambda *a, **k: anim_box.append(FakeAnimation(*a, **k)) or anim_box[0])
    monkeypatch.setattr(plt, "show", fake_show)
    assert millAnimate.main([str(result), "--plot", "--wait", "0.6"]) == 0
    plt.close("all")
    assert played == [0, 1, 2, 3]
    assert np.allclose(energy, [0.0, 0.01, 0.02, 0.03])


def test_showing_without_a_display_is_a_clear_error(result, capsys):
    expect_error([str(result)], capsys, "no interactive display", "--save")


# ------------------------------------------------- a real millRun.py folder ---

@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """A real millRun.py run: 20 grains in the smooth drum, frames 0 to 3."""
    out = tmp_path_factory.mktemp("real") / "run"
    assert millRun.main(["--mesh", os.path.join(MESHES, "drum.msh"), "--grains", "20",
                         "--time", "0.01", "--frames", "3", "--out", str(out), "--quiet"]) == 0
    return out


def test_replay_says_what_made_the_folder(real_run, result, tmp_path, capsys):
    """A folder found later says how to make it again: the replay prints the
    command line that made it (and an older folder, that it is unrecorded)."""
    assert millAnimate.main([str(real_run), "--png", str(tmp_path / "a.png"), "--dpi", "30"]) == 0
    err = capsys.readouterr().err
    meta = mill.read_meta(real_run)
    assert f"made by {meta['command']} (the built-in engine; mill {mill.__version__}" in err
    assert "--mesh" in meta["command"] and "--grains 20" in meta["command"]
    assert millAnimate.main([str(result), "--png", str(tmp_path / "b.png"), "--dpi", "30"]) == 0
    assert "unrecorded" in capsys.readouterr().err


def test_real_run_reads_back_as_written(real_run):
    meta = mill.read_meta(real_run)
    assert len(meta["radius"]) == 20 and len(meta["grid"]) > 0
    frames = list(millAnimate.FrameFollower(real_run, meta, wait=0.0))
    assert [f["number"] for f in frames] == [0, 1, 2, 3]
    times = np.array([f["time"] for f in frames])
    np.testing.assert_allclose(times, [0.0, 0.01 / 3, 0.02 / 3, 0.01], atol=meta["dt"])
    assert np.all(np.diff(times) > 0)
    series = millAnimate.time_series(mill.list_frames(real_run), meta)
    np.testing.assert_array_equal(series["time"], times)
    assert series["kinetic_energy"][0] == 0.0 < series["kinetic_energy"][-1]   # released at rest


def test_real_run_figure_draws_each_grain_and_the_stress_inside(real_run):
    import matplotlib.pyplot as plt
    meta = mill.read_meta(real_run)
    follower = millAnimate.FrameFollower(real_run, meta)
    first, last = follower.load(follower.paths[0]), follower.load(follower.paths[-1])
    fig, view = millAnimate.make_figure(meta, first, stress="pressure")
    millAnimate.draw_frame(view, last)
    np.testing.assert_array_equal(view["grains"].get_offsets(), last["x"])
    np.testing.assert_allclose(view["grains"].get_array(), np.hypot(*last["v"].T))
    shown = np.ma.masked_invalid(view["stress_art"].get_array())
    assert shown.count() == len(meta["grid"])          # one cell per grid point
    np.testing.assert_allclose(np.sort(shown.compressed()),
                               np.sort(millAnimate.stress_field(last["stress"], "pressure")))
    assert "frame 3" in view["text"].get_text()
    plt.close(fig)


def test_real_run_png_and_gif(real_run, tmp_path, capsys):
    png = tmp_path / "real.png"
    assert millAnimate.main([str(real_run), "--png", str(png), "--stress", "pressure",
                             "--plot", "--dpi", "40"]) == 0
    assert "t = 0.010 s" in capsys.readouterr().err              # the last frame
    assert_not_blank(png)
    assert_not_blank(tmp_path / "real_plot.png")
    gif = tmp_path / "real.gif"
    assert millAnimate.main([str(real_run), "--save", str(gif), "--color", "spin",
                             "--dpi", "30"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 4
    assert "(4 frames)" in capsys.readouterr().err


def test_frames_past_99999_are_last_for_the_animation_and_for_resume(real_run, tmp_path,
                                                                      capsys):
    """frame_100000.npz follows frame_99999.npz for every reader: millRun's
    five-digit glob used to miss it, so --resume went on from frame 99999."""
    import shutil
    folder = tmp_path / "long"
    shutil.copytree(real_run, folder)
    os.rename(folder / "frame_00001.npz", folder / "frame_99999.npz")
    os.rename(folder / "frame_00003.npz", folder / "frame_100000.npz")
    os.remove(folder / "frame_00002.npz")
    meta = mill.read_meta(folder)
    numbers = [f["number"] for f in millAnimate.FrameFollower(folder, meta, wait=0.0)]
    assert numbers == [0, 99999, 100000]
    _, state, next_number = millRun.load_for_resume(str(folder))
    assert next_number == 100001
    last = mill.read_frame(folder / "frame_100000.npz", meta)
    assert state.time == last["time"] and state.step == last["step"]
    png = tmp_path / "last.png"
    assert millAnimate.main([str(folder), "--png", str(png), "--dpi", "30"]) == 0
    assert f"t = {last['time']:.3f} s" in capsys.readouterr().err


def test_plot_shows_torque_power_and_angle_of_the_frames(real_run):
    import matplotlib.pyplot as plt
    meta = mill.read_meta(real_run)
    frames = load_frames(real_run, meta)
    series = millAnimate.time_series(mill.list_frames(real_run), meta)
    fig, _ = millAnimate.make_series_figure(series, meta)
    torque_ax, angle_ax = fig.axes[2], fig.axes[3]
    assert torque_ax.get_ylabel() == "motor torque (N m/m)"
    np.testing.assert_array_equal(torque_ax.lines[0].get_ydata(),
                                  [f["motor_torque"] for f in frames])
    # The power, omega times the torque, is the torque axis' right-hand scale.
    power_axis = torque_ax.child_axes[0]
    assert power_axis.get_ylabel() == "power (W/m)"
    lo, hi = torque_ax.get_ylim()
    np.testing.assert_allclose(power_axis.get_ylim(), (meta["omega"] * lo, meta["omega"] * hi))
    com, surface = angle_ax.lines
    np.testing.assert_array_equal(com.get_ydata(), [f["angle_com"] for f in frames])
    np.testing.assert_array_equal(surface.get_ydata(), [f["angle_surface"] for f in frames])
    plt.close(fig)


def test_a_version_1_folder_replays_and_plots_without_observables(result, tmp_path, capsys):
    for path in mill.list_frames(result):
        with np.load(path) as f:
            data = {k: f[k] for k in f.files if k in mill.frame_keys(1)}
        np.savez(path, **data)
    with np.load(result / "meta.npz") as m:
        np.savez(result / "meta.npz", **dict({k: m[k] for k in m.files}, format_version=1))
    png = tmp_path / "old.png"
    assert millAnimate.main([str(result), "--png", str(png), "--plot", "--dpi", "40"]) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert_not_blank(png)
    assert_not_blank(tmp_path / "old_plot.png")


# ------------------------------------------------------------ two species ---

@pytest.fixture
def species_result(tmp_path):
    """A hand-made folder of two species (grain i of species i % 2,
    TWO_SPECIES), 3 frames whose mixing index rises and segregation falls."""
    folder = tmp_path / "species"
    write_meta(folder, two_species=True)
    for k in range(3):
        write_frame(folder, k, two_species=True)
    return folder


def as_version_2(folder):
    """Rewrite a result folder as format version 2 wrote it: meta.npz without
    the species keys and the heat's (THERMAL_KEYS, which came later), frames
    without the SPECIES_OBSERVABLES."""
    for path in mill.list_frames(folder):
        with np.load(path) as f:
            data = {k: f[k] for k in f.files if k in mill.frame_keys(2)}
        assert not set(mill.SPECIES_OBSERVABLES) & set(data)
        np.savez(path, **data)
    with np.load(folder / "meta.npz") as m:
        data = {k: m[k] for k in m.files
                if k not in mill.SPECIES_KEYS and k not in mill.THERMAL_KEYS}
    np.savez(folder / "meta.npz", **dict(data, format_version=2))
    return folder


def species_rgba(meta):
    from matplotlib.colors import to_rgba_array
    return to_rgba_array(millAnimate.SPECIES_COLOURS)[meta["species"]]


def legend_texts(fig):
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_color_species_draws_each_grain_in_its_species_colour(species_result, tmp_path,
                                                              capsys):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba
    meta = mill.read_meta(species_result)
    frames = list(millAnimate.FrameFollower(species_result, meta, wait=0.0))
    assert set(meta["species"]) == {0, 1} and len(meta["species_spec"]) == 2
    blue, orange = map(to_rgba, millAnimate.SPECIES_COLOURS)
    assert blue != orange
    fig, view = millAnimate.make_figure(meta, frames[0], color="species")
    grains = view["grains"]
    expected = np.where((meta["species"] == 1)[:, None], orange, blue)
    np.testing.assert_array_equal(grains.get_facecolors(), expected)
    np.testing.assert_array_equal(grains.get_facecolors(), species_rgba(meta))
    assert grains.get_array() is None                  # no colour map ...
    assert len(fig.axes) == 1                          # ... and no colour bar
    # Later frames move the grains; each keeps its species' colour.
    millAnimate.draw_frame(view, frames[2])
    np.testing.assert_array_equal(grains.get_offsets(), frames[2]["x"])
    np.testing.assert_array_equal(grains.get_facecolors(), expected)
    # The legend names each species by its spec, in its colour.
    texts = legend_texts(fig)
    assert texts == ["species 0: r 3–5 mm, 1000 kg/m³, 50 % (10 grains)",
                     "species 1: r 1.5–2.5 mm, 2000 kg/m³, 50 % (10 grains)"]
    legend, = fig.legends
    assert [to_rgba(h.get_markerfacecolor()) for h in legend.legend_handles] == [blue, orange]
    assert legend.get_title().get_text() == "started layered"
    plt.close(fig)
    png = tmp_path / "species.png"
    assert millAnimate.main([str(species_result), "--png", str(png), "--color", "species",
                             "--dpi", "40"]) == 0
    assert "warning" not in capsys.readouterr().err
    img = matplotlib.image.imread(png)[..., :3]
    for colour in (blue, orange):                      # both colours are drawn
        assert np.any(np.all(np.abs(img - colour[:3]) < 0.02, axis=-1))


def test_color_species_of_a_one_species_folder_warns_and_draws_one_colour(result, tmp_path,
                                                                          capsys):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba
    png = tmp_path / "one.png"
    assert millAnimate.main([str(result), "--png", str(png), "--color", "species",
                             "--dpi", "40"]) == 0
    err = capsys.readouterr().err
    assert f"warning: {result} has one species" in err
    assert "without --species" in err and "species 0's colour" in err
    assert_not_blank(png)
    meta = mill.read_meta(result)
    follower = millAnimate.FrameFollower(result, meta)
    fig, view = millAnimate.make_figure(meta, follower.load(follower.paths[0]),
                                        color="species")
    np.testing.assert_array_equal(view["grains"].get_facecolors(),
                                  np.tile(to_rgba(millAnimate.SPECIES_COLOURS[0]),
                                          (N_GRAINS, 1)))
    assert legend_texts(fig) == ["species 0: r 3–5 mm, 1000 kg/m³, 100 % (20 grains)"]
    plt.close(fig)


@pytest.mark.parametrize("omega", [0.5, -2.0, 0.0])
def test_plot_species_panel_holds_mixing_and_segregation_against_turns(tmp_path, omega):
    import matplotlib.pyplot as plt
    folder = tmp_path / "species"
    write_meta(folder, omega=omega, two_species=True)
    for k in range(3):
        write_frame(folder, k, omega=omega, two_species=True)
    meta = mill.read_meta(folder)
    frames = load_frames(folder, meta)
    series = millAnimate.time_series(mill.list_frames(folder), meta)
    fig, update = millAnimate.make_series_figure(series, meta)
    assert len(fig.axes) == 5
    panel = fig.axes[4]
    lines = {line.get_gid(): line for line in panel.lines}
    t = np.array([f["time"] for f in frames])
    x = abs(omega) * t / (2 * np.pi) if omega else t
    assert panel.get_xlabel() == ("turns |ω| t / 2π" if omega else "time (s)")
    np.testing.assert_allclose(lines["mixing"].get_xdata(), x, rtol=1e-12)
    np.testing.assert_allclose(lines["segregation"].get_xdata(), x, rtol=1e-12)
    np.testing.assert_array_equal(lines["mixing"].get_ydata(),
                                  [f["mixing_index"] for f in frames])
    np.testing.assert_array_equal(lines["segregation"].get_ydata(),
                                  [f["segregation_index"] for f in frames])
    assert np.ptp(lines["mixing"].get_ydata()) > 0.5          # the hand-made values vary
    mixed = lines["mixed"]
    assert mixed.get_linestyle() == "--"
    np.testing.assert_array_equal(mixed.get_ydata(), [mill.MIXED_INDEX] * 2)
    # The time panels keep time on their x axis, the species panel its own.
    assert fig.axes[3].get_xlabel() == "time (s)"
    assert panel not in fig.axes[3].get_shared_x_axes().get_siblings(fig.axes[3])
    plt.close(fig)
    if omega != 0.5:
        return
    # On screen, a new frame extends the curves.
    write_frame(folder, 3, omega=omega, two_species=True)
    follower = millAnimate.FrameFollower(folder, meta)
    fig2, view = millAnimate.make_figure(meta, follower.load(follower.paths[0]))
    frame = follower.load(follower.paths[3])
    millAnimate.make_updater(view, series, update)(frame)
    assert lines["mixing"].get_ydata()[-1] == frame["mixing_index"] == 0.05 + 0.45 * 3
    assert lines["segregation"].get_xdata()[-1] == pytest.approx(
        abs(omega) * 0.03 / (2 * np.pi) if omega else 0.03)
    plt.close(fig)
    plt.close(fig2)


def test_plot_has_no_species_panel_for_one_species(result):
    import matplotlib.pyplot as plt
    meta = mill.read_meta(result)
    series = millAnimate.time_series(mill.list_frames(result), meta)
    assert np.isnan(series["mixing_index"]).all()
    fig, _ = millAnimate.make_series_figure(series, meta)
    assert len(fig.axes) == 4
    assert not [line for ax in fig.axes for line in ax.lines
                if line.get_gid() in ("mixing", "segregation", "mixed")]
    assert fig.axes[3].get_xlabel() == "time (s)"
    plt.close(fig)


def test_a_version_2_folder_replays_with_color_species_as_one_species(species_result,
                                                                     tmp_path, capsys):
    folder = as_version_2(species_result)
    meta = mill.read_meta(folder)
    assert meta["format_version"] == 2 and len(meta["species_spec"]) == 1
    png = tmp_path / "v2.png"
    assert millAnimate.main([str(folder), "--png", str(png), "--color", "species", "--plot",
                             "--dpi", "40"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"warning: {folder} has one species (result format version 2" in err
    assert_not_blank(png)
    assert_not_blank(tmp_path / "v2_plot.png")
    series = millAnimate.time_series(mill.list_frames(folder), meta)
    assert len(series["time"]) == 3 and np.isnan(series["segregation_index"]).all()
    fig, _ = millAnimate.make_series_figure(series, meta)
    assert len(fig.axes) == 4
    import matplotlib.pyplot as plt
    plt.close(fig)


@pytest.fixture(scope="module")
def real_species_run(tmp_path_factory):
    """A real millRun.py run of two species: 24 grains, frames 0 to 2."""
    out = tmp_path_factory.mktemp("species") / "run"
    assert millRun.main(["--mesh", os.path.join(MESHES, "drum.msh"), "--grains", "24",
                         "--time", "0.006", "--frames", "2", "--no-stress", "--out", str(out),
                         "--quiet", "--species", "4e-3:5e-3:2500:0.5",
                         "2e-3:2.5e-3:2500:0.5", "--layout", "layered"]) == 0
    return out


def test_real_species_run_colours_and_mixing_panel(real_species_run, tmp_path, capsys):
    import matplotlib.pyplot as plt
    meta = mill.read_meta(real_species_run)
    assert sorted(set(meta["species"])) == [0, 1]
    frames = load_frames(real_species_run, meta)
    png = tmp_path / "real.png"
    assert millAnimate.main([str(real_species_run), "--png", str(png), "--color", "species",
                             "--dpi", "30"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert_not_blank(png)
    follower = millAnimate.FrameFollower(real_species_run, meta)
    fig, view = millAnimate.make_figure(meta, follower.load(follower.paths[-1]),
                                        color="species")
    np.testing.assert_array_equal(view["grains"].get_facecolors(), species_rgba(meta))
    assert legend_texts(fig)[1].startswith("species 1: r 2–2.5 mm, 2500 kg/m³, 50 %")
    sfig, _ = millAnimate.make_series_figure(
        millAnimate.time_series(mill.list_frames(real_species_run), meta), meta)
    lines = {line.get_gid(): line for line in sfig.axes[4].lines}
    np.testing.assert_array_equal(lines["segregation"].get_ydata(),
                                  [f["segregation_index"] for f in frames])
    np.testing.assert_allclose(lines["mixing"].get_xdata(), [
        abs(meta["omega"]) * f["time"] / (2 * np.pi) for f in frames])
    plt.close(fig)
    plt.close(sfig)


@pytest.fixture(scope="module")
def real_sweep(tmp_path_factory):
    """A real millRun.py sweep: 3 speeds, 1 fill, very short runs."""
    out = tmp_path_factory.mktemp("sweep") / "sweep"
    assert millRun.main(["--mesh", MILL_MESH, "--radius",
                         "4e-3", "5e-3", "--kn", "3e7", "--fill", "0.08", "--froude", "0.1",
                         "0.4", "1.2", "--time", "0.02", "--frames", "4", "--no-stress",
                         "--jobs", "2", "--quiet", "--out", str(out)]) == 0
    return out


def test_sweep_figure_has_one_point_per_run_and_the_model_beside(real_sweep, tmp_path, capsys):
    import matplotlib.pyplot as plt
    png = tmp_path / "sweep.png"
    assert millAnimate.main([str(real_sweep), "--png", str(png), "--dpi", "40"]) == 0
    assert "(3 runs)" in capsys.readouterr().err
    assert_not_blank(png)
    table = mill.read_sweep(real_sweep)
    fig = millAnimate.make_sweep_figure(table, "")
    power, angle, torque = fig.axes
    points = {ax: np.array([c.lines[0].get_xydata()[0] for c in ax.containers])
              for ax in fig.axes}
    assert all(len(p) == 3 for p in points.values())
    np.testing.assert_allclose(np.sort(points[power][:, 0]), 100 * np.sqrt([0.1, 0.4, 1.2]))
    np.testing.assert_allclose(np.sort(points[angle][:, 0]), [0.1, 0.4, 1.2])
    # Each regime's marker; the model from each run's own folder.
    assert [c.lines[0].get_marker() for c in power.containers] == [
        millAnimate.REGIME_MARKERS[r] for r in table["regime"]]
    for k, run in enumerate(table["run"]):
        meta, summary = mill.read_meta(real_sweep / run), mill.read_summary(real_sweep / run)
        (x, _), (y, _), (angle_deg, _) = (summary["averages"][key] for key in
                                           ("com_x", "com_y", "angle_com"))
        model = meta["mass"].sum() * 9.81 * np.hypot(x, y) * np.sin(np.radians(angle_deg))
        assert millAnimate.hogg_fuerstenau_torque(table)[k] == pytest.approx(model)
        assert any(np.allclose(line.get_xydata(), [[table["critical_speed"][k], model]])
                   for line in torque.lines if line.get_markerfacecolor() == "none")
    plt.close(fig)
    expect_error([str(real_sweep), "--save", str(tmp_path / "a.gif")], capsys,
                 "is a sweep", "--png")


# ------------------------------------------------- a hand-made sweep.csv ---

REPEAT_FROUDES, REPEAT_FILLS, REPEAT_STARTS = (0.1, 0.4, 1.2), (0.1, 0.2), 4


def start_row(scene, start, froude, fill, rng, regime="cascading", two_species=False):
    """A row of sweep.csv (every column of SWEEP_COLUMNS) of start ``start``
    of ``scene``: each observable's time average spread across starts far
    more than its block-average error, so that the two cannot be mistaken.
    Without ``two_species`` the mixing and segregation indices are NaN, as
    millRun writes them for runs of one species; the collision columns are
    those of runs without --collisions, the heat's those of runs without heat."""
    row = dict(run=f"{scene}_start{start}", froude=froude,
               critical_speed=mill.critical_speed(froude), rpm=30.0, omega=3.0, fill=fill,
               grains=40, mass=0.5 + 0.01 * start, gravity=9.81, drum_radius=0.1,
               window_start=0.01, window_end=0.02, regime=regime, scene=scene, start=start,
               seed=7 + start, starts=REPEAT_STARTS, mixing_turns=math.nan,
               mixing_turns_se=math.nan, mu=0.5, restitution=0.5, kn=5e7, density=2500.0,
               rolling_friction=0.0)
    for k, key in enumerate(mill.OBSERVABLE_KEYS):
        row[f"{key}_mean"] = (k + 1) * (1.0 + froude + fill) + rng.normal(0.0, 0.3)
        row[f"{key}_se"] = 1e-3 * (k + 1)
    row.update(mill.collision_sweep_values({}))     # runs without --collisions: NaN and ""
    row.update(mill.heat_sweep_values({}))          # runs without heat: NaN
    row["com_x_mean"], row["com_y_mean"] = rng.uniform(0.01, 0.02), -rng.uniform(0.03, 0.04)
    row["angle_com_mean"] = 30.0 + 10 * froude + rng.normal(0.0, 2.0)
    if two_species:
        row["mixing_index_mean"] = 0.9 - 0.3 * froude + rng.normal(0.0, 0.05)
        row["segregation_index_mean"] = 0.1 + 0.2 * froude + rng.normal(0.0, 0.05)
        row["mixing_index_se"] = row["segregation_index_se"] = 1e-4
    else:
        for key in ("mixing_index", "segregation_index", "com1_x", "com1_y"):
            row[f"{key}_mean"] = row[f"{key}_se"] = math.nan
    return row


def write_repeats_sweep(folder, two_species=False, repeats=True):
    """A sweep.csv of --repeats 4: 3 speeds × 2 fills, each scene's 4 starts
    followed by its row of means across them (mill.across_starts); one scene's
    starts disagree on the regime.  Without ``repeats``: start 0 of each
    scene only, 6 runs of one start, each with its block-average errors."""
    rng = np.random.default_rng(3)
    rows = []
    for froude in REPEAT_FROUDES:
        for fill in REPEAT_FILLS:
            scene = f"froude{froude:g}_fill{fill:g}"
            starts = [start_row(scene, k, froude, fill, rng,
                                "rolling" if (froude, fill, k) == (0.4, 0.2, 3) else "cascading",
                                two_species)
                      for k in range(REPEAT_STARTS)]
            rows += starts + [mill.across_starts(starts)] if repeats else starts[:1]
    folder.mkdir()
    mill.write_sweep(folder, rows)
    return folder


@pytest.fixture
def repeats_sweep(tmp_path):
    """write_repeats_sweep's sweep of one species."""
    return write_repeats_sweep(tmp_path / "repeats")


def drawn_points(ax):
    """The (x, y, error) of each error-bar container of ``ax``: its marker's
    place and its bar's half length."""
    out = []
    for container in ax.containers:
        (x, y), = container.lines[0].get_xydata()
        (_, low), (_, high) = container.lines[2][0].get_segments()[0]
        out.append((x, y, (high - low) / 2))
    return np.array(out)


def sorted_points(xy):
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return xy[np.lexsort(xy.T[::-1])]


def test_repeats_sweep_draws_each_scene_s_mean_with_its_error_across_starts_and_each_start_behind(
        repeats_sweep, tmp_path, capsys):
    import matplotlib.pyplot as plt
    png = tmp_path / "repeats.png"
    assert millAnimate.main([str(repeats_sweep), "--png", str(png), "--dpi", "40"]) == 0
    assert "(6 scenes × 4 starts)" in capsys.readouterr().err
    assert_not_blank(png)
    table = mill.read_sweep(repeats_sweep)
    means, starts = np.flatnonzero(table["start"] == -1), np.flatnonzero(table["start"] >= 0)
    assert len(means) == 6 and len(starts) == 24
    fig = millAnimate.make_sweep_figure(table, "")
    power, angle, torque = fig.axes
    for ax, x, key in ((power, "critical_speed", "power"), (angle, "froude", "angle_com"),
                       (torque, "critical_speed", "motor_torque")):
        drawn = drawn_points(ax)
        # One error bar per scene, at its row of means ...
        expected = np.column_stack([table[x][means], table[f"{key}_mean"][means],
                                    table[f"{key}_se"][means]])
        np.testing.assert_allclose(drawn[np.lexsort(drawn.T[:2][::-1])],
                                   expected[np.lexsort(expected.T[:2][::-1])], rtol=1e-9)
        # ... its half length the spread of the starts' means, std / sqrt(4),
        # not any run's (much smaller) block-average error.
        for x_mean, y_mean, error in drawn:
            scene = means[np.isclose(table[x][means], x_mean)
                          & np.isclose(table[f"{key}_mean"][means], y_mean)]
            of_scene = starts[table["scene"][starts] == table["scene"][scene[0]]]
            spread = table[f"{key}_mean"][of_scene]
            assert error == pytest.approx(spread.std(ddof=1) / 2, rel=1e-6)
            assert error > 10 * table[f"{key}_se"][of_scene].max()
        # Each start, a faint point without an error bar behind its scene's.
        behind = [line for line in ax.lines if line.get_gid() == "start"]
        assert all(line.get_alpha() < 1 for line in behind)
        np.testing.assert_allclose(
            sorted_points([line.get_xydata() for line in behind]),
            sorted_points(np.column_stack([table[x][starts], table[f"{key}_mean"][starts]])),
            rtol=1e-9)
        # The lines of each fill join the means only, in order of speed.
        for fill in REPEAT_FILLS:
            line, = [line for line in ax.lines if line.get_label() == f"fill {fill:g}"]
            of_fill = means[np.isclose(table["fill"][means], fill)]
            of_fill = of_fill[np.argsort(table["critical_speed"][of_fill])]
            np.testing.assert_allclose(line.get_xydata(), np.column_stack(
                [table[x][of_fill], table[f"{key}_mean"][of_fill]]), rtol=1e-9)
    # Hogg & Fuerstenau's torque of each scene, from its means.
    model = [line.get_xydata() for line in torque.lines if line.get_markerfacecolor() == "none"]
    r_com = np.hypot(table["com_x_mean"][means], table["com_y_mean"][means])
    np.testing.assert_allclose(sorted_points(model), sorted_points(np.column_stack([
        table["critical_speed"][means], table["mass"][means] * 9.81 * r_com
        * np.sin(np.radians(table["angle_com_mean"][means]))])), rtol=1e-9)
    # The scene whose starts disagree keeps its regime's marker ("cascading (3/4)" is no key).
    assert "cascading (3/4)" in set(table["regime"])
    assert {c.lines[0].get_marker() for c in power.containers} == {"D"}
    labels = [text.get_text() for ax in fig.axes for text in ax.get_legend().get_texts()]
    assert "mean of 4 starts ± s.e. across starts" in labels and "one start" in labels
    assert "measured ± s.e." not in labels
    plt.close(fig)


def test_a_sweep_csv_older_than_repeats_still_draws_one_point_per_run(repeats_sweep, tmp_path,
                                                                       capsys):
    """A sweep.csv written before --repeats lacks scene, start, seed and
    starts: each row is a run of its own, drawn with its block-average error."""
    import matplotlib.pyplot as plt
    lines = (repeats_sweep / "sweep.csv").read_text().splitlines()
    header = lines[0].split(",")
    keep = [k for k, key in enumerate(header) if key not in mill.SWEEP_REPEAT_COLUMNS]
    starts_only = [line.split(",") for line in lines[1:]
                   if line.split(",")[header.index("start")] == "0"]        # 6 runs
    old = tmp_path / "old"
    old.mkdir()
    (old / "sweep.csv").write_text("\n".join(",".join(cells[k] for k in keep)
                                             for cells in [header] + starts_only) + "\n")
    assert not set(mill.SWEEP_REPEAT_COLUMNS) & set((old / "sweep.csv").read_text()
                                                    .splitlines()[0].split(","))
    png = tmp_path / "old.png"
    assert millAnimate.main([str(old), "--png", str(png), "--dpi", "40"]) == 0
    assert "(6 runs)" in capsys.readouterr().err
    assert_not_blank(png)
    table = mill.read_sweep(old)
    fig = millAnimate.make_sweep_figure(table, "")
    power = fig.axes[0]
    drawn = drawn_points(power)
    np.testing.assert_allclose(drawn[np.argsort(drawn[:, 2])][:, 2], np.sort(table["power_se"]))
    assert len(drawn) == 6
    assert not [line for ax in fig.axes for line in ax.lines if line.get_gid() == "start"]
    assert "measured ± s.e." in [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    plt.close(fig)


@pytest.mark.parametrize("repeats", [True, False])
def test_species_sweep_draws_segregation_and_mixing_with_their_error_bars(tmp_path, capsys,
                                                                          repeats):
    """A sweep of two-species runs gains panels of the segregation and
    mixing indices against speed: across-start errors on rows of means,
    block errors on single runs, each start faint behind its scene's."""
    import matplotlib.pyplot as plt
    folder = write_repeats_sweep(tmp_path / "species", two_species=True, repeats=repeats)
    if repeats:
        png = tmp_path / "species.png"
        assert millAnimate.main([str(folder), "--png", str(png), "--dpi", "30"]) == 0
        assert "(6 scenes × 4 starts)" in capsys.readouterr().err
        assert_not_blank(png)
    table = mill.read_sweep(folder)
    assert millAnimate.sweep_has_species(table)
    fig = millAnimate.make_sweep_figure(table, "")
    assert len(fig.axes) == 5
    points, starts = millAnimate.sweep_points(table)
    assert len(points) == 6 and len(starts) == (24 if repeats else 0)
    for ax, key in ((fig.axes[3], "segregation_index"), (fig.axes[4], "mixing_index")):
        drawn = drawn_points(ax)
        expected = np.column_stack([table["critical_speed"][points],
                                    table[f"{key}_mean"][points], table[f"{key}_se"][points]])
        np.testing.assert_allclose(sorted_points(drawn[:, :2]), sorted_points(expected[:, :2]),
                                   rtol=1e-9)
        np.testing.assert_allclose(np.sort(drawn[:, 2]), np.sort(expected[:, 2]), rtol=1e-6)
        if repeats:      # the spread across starts, far above any block error
            assert drawn[:, 2].min() > 10 * table[f"{key}_se"][starts].max()
        else:
            np.testing.assert_allclose(drawn[:, 2], 1e-4, rtol=1e-6)
        behind = [line for line in ax.lines if line.get_gid() == "start"]
        np.testing.assert_allclose(
            sorted_points([line.get_xydata() for line in behind]),
            sorted_points(np.column_stack([table["critical_speed"][starts],
                                           table[f"{key}_mean"][starts]])), rtol=1e-9)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert millAnimate.error_bar_meaning(table, points) in labels
    mixed, = [line for line in fig.axes[4].lines if line.get_gid() == "mixed"]
    np.testing.assert_array_equal(mixed.get_ydata(), [mill.MIXED_INDEX] * 2)
    assert "segregation" in fig.axes[3].get_ylabel() and "mixing" in fig.axes[4].get_ylabel()
    plt.close(fig)


def test_a_sweep_of_one_species_has_no_species_panels(repeats_sweep):
    import matplotlib.pyplot as plt
    table = mill.read_sweep(repeats_sweep)
    assert np.isnan(table["segregation_index_mean"]).all()
    assert not millAnimate.sweep_has_species(table)
    fig = millAnimate.make_sweep_figure(table, "")
    assert len(fig.axes) == 3
    assert tuple(fig.get_size_inches()) == (13.0, 4.3)
    plt.close(fig)


def test_a_law_sweep_figure_puts_the_swept_law_on_the_x_axis(tmp_path, capsys):
    """A sweep over --mu and --restitution: by default every panel against
    mu (the first law quantity that varies), one line per restitution;
    --x restitution the other way round."""
    import matplotlib.pyplot as plt
    out = tmp_path / "laws"
    assert millRun.main(["--mesh", MILL_MESH, "--radius", "4e-3", "5e-3", "--kn", "3e7",
                         "--fill", "0.05", "--mu", "0.2", "0.6", "--restitution", "0.3",
                         "0.9", "--time", "0.02", "--frames", "4", "--no-stress", "--quiet",
                         "--out", str(out)]) == 0
    table = mill.read_sweep(out)
    assert millAnimate.sweep_axis(table) == "mu"
    for x, values, lines in (("mu", [0.2, 0.6], ["e 0.3", "e 0.9"]),
                             ("restitution", [0.3, 0.9], ["μ 0.2", "μ 0.6"])):
        fig = millAnimate.make_sweep_figure(table, "", x if x != "mu" else None)
        power, angle, torque = fig.axes
        assert millAnimate.SWEEP_AXES[x][1] == power.get_xlabel() == angle.get_xlabel()
        xs = np.array([c.lines[0].get_xydata()[0, 0] for c in power.containers])
        np.testing.assert_allclose(np.unique(np.round(xs, 6)), values)
        assert [t.get_text() for t in power.get_legend().get_texts()][:2] == lines
        plt.close(fig)
    png = tmp_path / "laws.png"
    assert millAnimate.main([str(out), "--x", "restitution", "--png", str(png),
                             "--dpi", "40"]) == 0
    assert_not_blank(png)


# ------------------------------------------------------------- collisions ---

def collision_run_args(out, *extra):
    """A tiny millRun.py --collisions run: 24 grains in the lifter mill,
    0.05 s (the charge lands in it: tens of closed events), frames 0 to 5."""
    return ["--mesh", MILL_MESH, "--radius", "4e-3", "5e-3", "--kn", "3e7", "--fill", "0.05",
            "--time", "0.05", "--frames", "5", "--no-stress", "--collisions", "--quiet",
            "--out", str(out), *extra]


@pytest.fixture(scope="module")
def collision_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("collisions") / "run"
    assert millRun.main(collision_run_args(out)) == 0
    return out


def test_wear_png_draws_the_boundary_s_wear_summed_from_frame_0(collision_run, tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    png = tmp_path / "wear.png"
    assert millAnimate.main([str(collision_run), "--wear", "shear", "--png", str(png),
                             "--dpi", "40"]) == 0
    assert_not_blank(png)
    meta = mill.read_meta(collision_run)
    assert meta["collisions"]
    frames = load_frames(collision_run, meta)
    for k, frame in enumerate(frames):
        frame["number"] = k
    history = millAnimate.CollisionHistory(collision_run, meta)
    # Each frame holds its own interval: the wear shown is the sum up to it.
    for k in (0, 3, len(frames) - 1):
        records = history.upto(frames[k])
        assert len(records) == k + 1
        np.testing.assert_allclose(millAnimate.cumulative_wear(records, "shear"),
                                   sum(f["segment_wear"][:, 2] for f in frames[:k + 1]),
                                   rtol=1e-12, atol=0)
    total = sum(f["segment_wear"] for f in frames)
    assert total[:, 2].max() > 0 and not np.allclose(total[:, 2], total[:, 1])
    np.testing.assert_array_equal(
        millAnimate.cumulative_wear(history.upto(frames[-1]), "impacts"), total[:, 0])
    # The figure of the last frame alone (--png, --every) still sums every frame.
    fig, view = millAnimate.make_figure(meta, frames[-1], wear="shear",
                                        history=millAnimate.CollisionHistory(collision_run,
                                                                             meta))
    art = view["wear_art"]
    shown = art.get_array()
    np.testing.assert_allclose(shown.filled(0.0), total[:, 2], rtol=1e-12)
    assert np.array_equal(np.ma.getmaskarray(shown), ~(total[:, 2] > 0))  # no wear: masked
    assert isinstance(art.norm, LogNorm) and art.norm.vmax >= total[:, 2].max()
    assert art.get_linewidths()[0] > view["walls"].get_linewidths()[0]
    assert "(J/m; grey: none)" in millAnimate.wear_label("shear")
    assert "(count;" in millAnimate.wear_label("impacts")
    plt.close(fig)


def test_wear_of_a_run_without_collisions_is_a_clear_error(result, tmp_path, capsys):
    expect_error([str(result), "--wear", "shear", "--png", str(tmp_path / "a.png")], capsys,
                 "--wear shear needs the collision events", str(result),
                 "run millRun.py with --collisions")
    assert not (tmp_path / "a.png").exists()


def test_spectrum_is_the_rate_above_each_energy_of_the_frames_so_far(collision_run):
    import matplotlib.pyplot as plt
    meta = mill.read_meta(collision_run)
    frames = load_frames(collision_run, meta)
    rates = millAnimate.rate_above(frames)
    assert rates.shape == (2, len(mill.SPECTRUM_EDGES))
    assert np.all(np.diff(rates, axis=1) <= 0)                  # non-increasing in E
    elapsed = frames[-1]["time"] - frames[0]["time"]
    events = sum(f["collision_count"] for f in frames)
    assert events.min() > 0
    np.testing.assert_allclose(rates[:, 0], events / elapsed, rtol=1e-12)
    assert rates[:, -1].max() == 0                               # none at 10 kJ/m
    assert np.isnan(millAnimate.rate_above(frames[:1])).all()   # no time yet
    # Over the summary's window, the summary's own spectrum.
    summary = mill.read_summary(collision_run)
    times = np.array([f["time"] for f in frames])
    first, last = (int(np.argmin(abs(times - t))) for t in summary["collision_window"])
    np.testing.assert_allclose(millAnimate.rate_above(frames[first:last + 1]),
                               summary["collision_rate_above"][:, 0], rtol=1e-12)
    # The panel beside the frame draws it, zero rates masked (a log axis has no 0).
    for k, frame in enumerate(frames):
        frame["number"] = k
    fig, view = millAnimate.make_figure(meta, frames[-1], wear="impacts",
                                        history=millAnimate.CollisionHistory(collision_run,
                                                                             meta))
    ax = view["spectrum_ax"]
    assert ax.get_xscale() == ax.get_yscale() == "log"
    for line, rate in zip(view["spectrum_lines"], rates):
        y = line.get_ydata()
        np.testing.assert_allclose(np.ma.filled(y, 0.0), rate, rtol=1e-12)
        assert np.array_equal(np.ma.getmaskarray(y), rate == 0)
    assert [line.get_linestyle() for line in view["spectrum_lines"]] == ["-", "--"]
    plt.close(fig)


def test_sweep_spectra_draw_each_speed_s_collision_spectrum(tmp_path, capsys, real_sweep):
    import matplotlib.pyplot as plt
    out = tmp_path / "sweep"
    assert millRun.main(collision_run_args(out, "--froude", "0.3", "1.0")) == 0
    png = tmp_path / "spectra.png"
    assert millAnimate.main([str(out), "--spectra", "--png", str(png), "--dpi", "40"]) == 0
    assert "(2 runs)" in capsys.readouterr().err
    assert_not_blank(png)
    table = mill.read_sweep(out)
    fig = millAnimate.make_spectra_figure(out, table, "")
    ax, = fig.axes
    assert ax.get_xscale() == ax.get_yscale() == "log"
    lines = {line.get_gid(): line for line in ax.lines}
    assert len(lines) == 4
    for run in table["run"]:
        rate = mill.read_summary(out / run)["collision_rate_above"][:, 0]
        assert rate[:, 0].min() > 0
        for row, kind, style in ((0, "grain-grain", "-"), (1, "grain-wall", "--")):
            line = lines[f"{run}:{kind}"]
            assert line.get_linestyle() == style
            np.testing.assert_array_equal(line.get_xdata(), mill.SPECTRUM_EDGES)
            np.testing.assert_array_equal(np.ma.filled(line.get_ydata(), 0.0), rate[row])
            assert np.array_equal(np.ma.getmaskarray(line.get_ydata()), rate[row] == 0)
    runs = list(table["run"])
    assert lines[f"{runs[0]}:grain-grain"].get_color() != lines[f"{runs[1]}:grain-grain"] \
        .get_color()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:2] == [millAnimate.speed_label(table, k) for k in range(2)]
    assert labels[0].startswith("Fr 0.3") and labels[1].startswith("Fr 1 ")
    plt.close(fig)
    # A sweep run without --collisions, and the options on the wrong kind of folder.
    expect_error([str(real_sweep), "--spectra", "--png", str(tmp_path / "a.png")], capsys,
                 "--spectra needs each run's collision spectrum", "without --collisions",
                 "millRun.py --collisions")
    expect_error([str(out), "--wear", "shear", "--png", str(tmp_path / "b.png")], capsys,
                 "is a sweep", "--spectra")
    expect_error([str(out / runs[0]), "--spectra", "--png", str(tmp_path / "c.png")], capsys,
                 "--spectra draws a sweep folder", "--wear")


# ------------------------------------------------------------------- heat ---

def heated_run_args(out, *extra):
    """A tiny heated millRun.py run: 30 grains in the lifter mill, its walls
    at 600 K between 200 and 340 deg (where the charge lands: h finite from
    frame 2), the others adiabatic, grains from 300 K, frames 0 to 3."""
    return ["--mesh", MILL_MESH, "--grains", "30", "--radius", "4e-3", "5e-3", "--kn", "3e7",
            "--time", "0.04", "--frames", "3", "--no-stress", "--quiet",
            "--wall-temperature", "600", "--conductivity", "2000", "--heated-arc", "200", "340",
            "--out", str(out), *extra]


@pytest.fixture(scope="module")
def heated_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("heat") / "run"
    assert millRun.main(heated_run_args(out)) == 0
    return out


def test_color_temperature_colours_each_grain_by_its_temperature(heated_run, tmp_path,
                                                                 capsys):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba
    png = tmp_path / "heat.png"
    assert millAnimate.main([str(heated_run), "--color", "temperature", "--png", str(png),
                             "--dpi", "40"]) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert_not_blank(png)
    meta = mill.read_meta(heated_run)
    assert meta["thermal"] and meta["initial_temperature"] == 300.0
    heated = np.isfinite(meta["wall_temperature"])
    assert 0 < heated.sum() < len(heated)            # some walls heated, some adiabatic
    frames = list(millAnimate.FrameFollower(heated_run, meta, wait=0.0))
    last = frames[-1]
    assert np.ptp(last["temperature"]) > 0           # the bed has begun to heat, unevenly
    np.testing.assert_array_equal(millAnimate._grain_values(last, "temperature"),
                                  last["temperature"])
    fig, view = millAnimate.make_figure(meta, frames[0], color="temperature")
    grains = view["grains"]
    np.testing.assert_array_equal(grains.get_array(), frames[0]["temperature"])
    # From the initial temperature to the hottest wall's, the same for every frame.
    assert (grains.norm.vmin, grains.norm.vmax) == (300.0, 600.0) == (
        meta["initial_temperature"], np.nanmax(meta["wall_temperature"]))
    millAnimate.draw_frame(view, last)
    np.testing.assert_array_equal(grains.get_array(), last["temperature"])
    np.testing.assert_array_equal(grains.get_offsets(), last["x"])
    assert (grains.norm.vmin, grains.norm.vmax) == (300.0, 600.0)
    colorbar_label = fig.axes[1].get_ylabel()
    assert colorbar_label.startswith("grain temperature T (K)") and "600 K" in colorbar_label
    # The heated walls red and thicker, the adiabatic ones the normal black wall.
    walls = view["walls"]
    colours, widths = walls.get_colors(), np.asarray(walls.get_linewidths())
    np.testing.assert_array_equal(colours[heated], [to_rgba(millAnimate.HEATED_WALL_COLOUR)]
                                  * heated.sum())
    np.testing.assert_array_equal(colours[~heated], [to_rgba("k")] * (~heated).sum())
    assert np.all(widths[heated] > widths[~heated][0]) and widths[~heated][0] == 1.2
    plt.close(fig)
    # --vmax moves the top (the bed's first kelvins made visible), not below the start.
    fig, view = millAnimate.make_figure(meta, last, color="temperature", vmax=300.1)
    assert (view["grains"].norm.vmin, view["grains"].norm.vmax) == (300.0, 300.1)
    plt.close(fig)
    expect_error([str(heated_run), "--color", "temperature", "--vmax", "250", "--png",
                  str(tmp_path / "low.png")], capsys, "--vmax 250", "starts at 300 K")


def test_temperature_scale_of_cooling_and_adiabatic_runs():
    frame = {"temperature": np.array([310.0, 320.0, 315.0])}
    walls = np.array([600.0, math.nan, 500.0])
    meta = dict(initial_temperature=300.0, wall_temperature=walls)
    assert millAnimate.temperature_limits(meta, frame) == (300.0, 600.0)
    # Walls colder than the start: the scale reaches down to the coldest.
    meta["wall_temperature"] = np.array([250.0, math.nan, 280.0])
    assert millAnimate.temperature_limits(meta, frame) == (250.0, 300.0)
    # Every wall adiabatic: the frame's span, at least 1 K wide.
    meta["wall_temperature"] = np.full(3, math.nan)
    assert millAnimate.temperature_limits(meta, frame) == (310.0, 320.0)
    assert millAnimate.temperature_limits(meta, {"temperature": np.full(3, 300.0)}) == (
        299.5, 300.5)
    assert "every wall adiabatic" in millAnimate._temperature_label(meta)


def test_color_temperature_of_a_run_without_heat_is_a_clear_error(result, real_run, tmp_path,
                                                                  capsys):
    for folder in (result, real_run):
        assert not mill.read_meta(folder)["thermal"]
        expect_error([str(folder), "--color", "temperature", "--png", str(tmp_path / "a.png")],
                     capsys, "--color temperature needs the grains' temperatures", str(folder),
                     "thermal False", "run millRun.py with --wall-temperature")
        assert not (tmp_path / "a.png").exists()


def heat_panels(fig):
    """The temperature and h panels of a series figure, by their lines' gids."""
    def panel(gid):
        found = [ax for ax in fig.axes for line in ax.lines if line.get_gid() == gid]
        return found[0] if found else None
    return panel("bed_temperature"), panel("heat_transfer_coefficient")


def gid_lines(ax, gid):
    return [line for line in ax.lines if line.get_gid() == gid]


def test_plot_of_a_heated_run_has_its_bed_temperature_and_h(heated_run, tmp_path):
    import matplotlib.pyplot as plt
    png = tmp_path / "heat.png"
    assert millAnimate.main([str(heated_run), "--png", str(png), "--plot", "--dpi", "40"]) == 0
    assert_not_blank(tmp_path / "heat_plot.png")
    meta = mill.read_meta(heated_run)
    frames = load_frames(heated_run, meta)
    t = np.array([f["time"] for f in frames])
    bed = np.array([f["bed_temperature"] for f in frames])
    spread = np.array([f["temperature_spread"] for f in frames])
    h = np.array([f["heat_transfer_coefficient"] for f in frames])
    assert np.isnan(h[0]) and np.isfinite(h).sum() >= 2     # dry at first, then wetted
    assert spread.max() > 0
    series = millAnimate.time_series(mill.list_frames(heated_run), meta)
    fig, update = millAnimate.make_series_figure(series, meta)
    assert len(fig.axes) == 6
    tax, hax = heat_panels(fig)
    assert (tax, hax) == (fig.axes[4], fig.axes[5])
    assert tax.get_ylabel() == "temperature (K)"
    line, = gid_lines(tax, "bed_temperature")
    np.testing.assert_array_equal(line.get_xdata(), t)
    np.testing.assert_array_equal(line.get_ydata(), bed)
    wall, = gid_lines(tax, "wall_temperature")
    assert wall.get_linestyle() == "--"
    np.testing.assert_array_equal(wall.get_ydata(), [600.0, 600.0])
    band, = [c for c in tax.collections if c.get_gid() == "temperature_spread"]
    y = np.concatenate([path.vertices[:, 1] for path in band.get_paths()])
    assert y.min() == pytest.approx((bed - spread).min(), abs=1e-9)
    assert y.max() == pytest.approx((bed + spread).max(), abs=1e-9)
    assert tax.get_ylim()[1] >= 600.0                       # the wall in view
    # h: its NaN frames (no heated wall touched) left out.
    hline, = gid_lines(hax, "heat_transfer_coefficient")
    wet = np.isfinite(h)
    np.testing.assert_array_equal(hline.get_xdata(), t[wet])
    np.testing.assert_array_equal(hline.get_ydata(), h[wet])
    assert "W/(m² K)" in hax.get_ylabel()
    # The heat panels are time panels: one x axis, labelled at the bottom one.
    assert hax.get_xlabel() == "time (s)" and fig.axes[3].get_xlabel() == ""
    assert tax in hax.get_shared_x_axes().get_siblings(fig.axes[0])
    plt.close(fig)
    # On screen, a new frame extends the curves.
    paths = mill.list_frames(heated_run)
    series = millAnimate.time_series(paths[:2], meta)
    fig, update = millAnimate.make_series_figure(series, meta)
    tax, hax = heat_panels(fig)
    hline, = gid_lines(hax, "heat_transfer_coefficient")
    assert len(hline.get_xdata()) == 0                      # frames 0 and 1 are dry
    follower = millAnimate.FrameFollower(heated_run, meta)
    fig2, view = millAnimate.make_figure(meta, follower.load(paths[0]))
    updater = millAnimate.make_updater(view, series, update)
    for path in paths[2:]:
        updater(follower.load(path))
    np.testing.assert_array_equal(gid_lines(tax, "bed_temperature")[0].get_ydata(), bed)
    np.testing.assert_array_equal(hline.get_ydata(), h[wet])
    assert len([c for c in tax.collections if c.get_gid() == "temperature_spread"]) == 1
    plt.close(fig)
    plt.close(fig2)


def test_plot_of_a_run_without_heat_has_no_heat_panels(result, real_run):
    import matplotlib.pyplot as plt
    for folder in (result, real_run):
        meta = mill.read_meta(folder)
        series = millAnimate.time_series(mill.list_frames(folder), meta)
        assert np.isnan(series["bed_temperature"]).all()
        fig, _ = millAnimate.make_series_figure(series, meta)
        assert len(fig.axes) == 4
        assert heat_panels(fig) == (None, None)
        assert "temperature (K)" not in [ax.get_ylabel() for ax in fig.axes]
        assert fig.axes[3].get_xlabel() == "time (s)"
        plt.close(fig)


def test_heated_sweep_draws_h_beside_the_wall_contacts_and_penetration_theory(tmp_path):
    """A sweep of heated runs at two speeds gains a panel, last, of h with
    its errors, the wall contacts' h_ws dotted and penetration theory's
    h_pen dashed, each the sweep.csv column of its runs (log scale: h_pen
    is some 5 times h here)."""
    import matplotlib.pyplot as plt
    out = tmp_path / "sweep"
    # (the whole shell heated: the later --heated-arc is the one taken)
    assert millRun.main(heated_run_args(out, "--froude", "0.3", "0.8", "--heated-arc", "0",
                                        "360")) == 0
    table = mill.read_sweep(out)
    assert millAnimate.sweep_has_heat(table)
    fig = millAnimate.make_sweep_figure(table, "")
    heat = fig.axes[-1]
    assert len(fig.axes) == 4 and heat.get_yscale() == "log"
    order = np.argsort(table["froude"])
    contacts = [line for line in heat.get_lines() if line.get_gid() == "wall_contact_coefficient"]
    assert len(contacts) == 1
    np.testing.assert_allclose(contacts[0].get_ydata(),
                               table["wall_contact_coefficient_mean"][order])
    dashed = [line for line in heat.get_lines() if line.get_linestyle() == "--"]
    np.testing.assert_allclose(dashed[0].get_ydata(), table["penetration_coefficient_mean"][order])
    assert (table["penetration_coefficient_mean"] > table["heat_transfer_coefficient_mean"]).all()
    plt.close(fig)
    assert not millAnimate.sweep_has_heat(dict(heat_transfer_coefficient_mean=[math.nan]))
