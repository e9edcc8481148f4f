"""The result format of mill.py (section "result format"): writing, listing
and strict reading of meta.npz and frame files."""

import os

import numpy as np
import pytest

import mill

N, NSEG, M, Q = 3, 4, 2, 2


def a_meta():
    c = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    return dict(format_version=mill.FORMAT_VERSION,
                segments=np.stack([c, np.roll(c, -1, axis=0)], axis=1),
                radius=np.full(N, 3e-3), mass=np.full(N, 0.07), density=2500.0,
                param=np.array([5e7, 20.0, 2e5, 10.0, 0.5]), dt=1e-5, contact_time=3e-4,
                omega=2.0, rotate_boundary=True, gravity=np.array([0.0, -9.81]),
                grid=np.zeros((M, 2)), stress_radius=0.012, mesh="box.msh",
                frame_interval=0.01)


def a_frame(k=0):
    return dict(time=0.01 * k, step=1000 * k, x=np.arange(2.0 * N).reshape(N, 2) * 1e-3,
                v=np.zeros((N, 2)), w=np.zeros(N), segments=a_meta()["segments"],
                force=np.ones((N, 2)), torque=np.ones(N), n_contacts=Q,
                contact_kind=np.array([0, 1]), contact_i=np.array([0, 2]),
                contact_j=np.array([1, 3]), contact_dt=np.array([1e-6, -2e-6]),
                kinetic_energy=1.0, rotational_energy=0.5, potential_energy=-2.0,
                elastic_energy=0.01, dissipated_energy=0.2, max_overlap=0.003,
                stress=np.zeros((M, 2, 2)), motor_torque=0.3, power=0.6, com_x=0.01,
                com_y=-0.05, angle_com=11.3, angle_surface=np.nan, free_flight=0.0,
                co_rotating=0.4, mixing_index=0.5, mixing_left_out=0.1, segregation_index=0.02,
                com0_x=0.01, com0_y=-0.06, com1_x=0.02, com1_y=-0.04)


@pytest.fixture
def folder(tmp_path):
    mill.write_meta(tmp_path, a_meta())
    return tmp_path


def savez(path, **data):
    with open(path, "wb") as fh:
        np.savez(fh, **data)


def test_meta_and_frame_round_trip_with_plain_python_scalars(folder):
    meta = mill.read_meta(folder)
    assert set(meta) == set(mill.META_KEYS)
    for key, value in a_meta().items():
        np.testing.assert_array_equal(meta[key], value)
    assert type(meta["format_version"]) is int and type(meta["dt"]) is float
    assert type(meta["rotate_boundary"]) is bool and meta["mesh"] == "box.msh"
    path = mill.write_frame(folder, 7, a_frame(7))
    assert path == os.path.join(folder, "frame_00007.npz")
    frame = mill.read_frame(path, meta)
    assert set(frame) == set(mill.FRAME_KEYS)
    for key, value in a_frame(7).items():
        np.testing.assert_array_equal(frame[key], value)
    assert type(frame["step"]) is int and type(frame["time"]) is float
    assert sorted(os.listdir(folder)) == ["frame_00007.npz", "meta.npz"]   # no .tmp left


def test_write_goes_through_a_dot_name_synced_then_renamed(folder, monkeypatch):
    seen = []
    fsync = os.fsync

    def spy(fd):
        seen.append(sorted(os.listdir(folder)))
        fsync(fd)
    monkeypatch.setattr(os, "fsync", spy)
    mill.write_frame(folder, 3, a_frame(3))
    assert seen == [[".frame_00003.npz.tmp", "meta.npz"]]
    assert sorted(os.listdir(folder)) == ["frame_00003.npz", "meta.npz"]


def test_writers_take_exactly_the_keys_of_the_format(folder):
    frame = a_frame()
    del frame["stress"]
    with pytest.raises(mill.ResultError, match="lacks stress"):
        mill.write_frame(folder, 0, frame)
    with pytest.raises(mill.ResultError, match="colour not in the result format"):
        mill.write_frame(folder, 0, dict(a_frame(), colour=1))
    with pytest.raises(mill.ResultError, match="n_contacts is 5"):
        mill.write_frame(folder, 0, dict(a_frame(), n_contacts=5))
    with pytest.raises(mill.ResultError, match=r"mass has shape \(2,\), expected \(n,\) "
                                               r"with n = 3 as in radius"):
        mill.write_meta(folder, dict(a_meta(), mass=np.ones(2)))
    assert os.listdir(folder) == ["meta.npz"]


def test_frame_names_and_numbers():
    assert mill.frame_path("r", 0) == os.path.join("r", "frame_00000.npz")
    assert mill.frame_path("r", 123456) == os.path.join("r", "frame_123456.npz")
    for bad in (-1, 1.0, True, "3"):
        with pytest.raises(ValueError):
            mill.frame_path("r", bad)
    assert mill.frame_number("r/frame_100000.npz") == 100000
    for name in ("meta.npz", ".frame_00001.npz.tmp", "frame_.npz", "frame_1a.npz",
                 "frame_\u0661.npz", "frame_00001.npy"):
        assert mill.frame_number(name) is None, name


def test_list_frames_sorts_by_number_past_99999(tmp_path):
    for name in ("frame_100000.npz", "frame_99999.npz", "frame_00002.npz", "frame_10.npz",
                 ".frame_100001.npz.tmp", "meta.npz", "frame_x.npz"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "frame_00003.npz").mkdir()
    names = [os.path.basename(p) for p in mill.list_frames(tmp_path)]
    assert names == ["frame_00002.npz", "frame_10.npz", "frame_99999.npz", "frame_100000.npz"]
    with pytest.raises(mill.ResultError, match="cannot list .*nope"):
        mill.list_frames(tmp_path / "nope")


def expect(words, call, *args):
    with pytest.raises(mill.ResultError) as info:
        call(*args)
    for word in words:
        assert word in str(info.value), str(info.value)


def test_read_meta_refuses_a_folder_it_cannot_use(tmp_path):
    expect(["nope", "does not exist"], mill.read_meta, tmp_path / "nope")
    (tmp_path / "file").write_text("x")
    expect(["file", "is not a folder"], mill.read_meta, tmp_path / "file")
    expect(["has no meta.npz"], mill.read_meta, tmp_path)


@pytest.mark.parametrize("change, words", [
    (lambda p: p.write_bytes(b"\x80\x04garbage"), ["not an .npz file"]),
    (lambda p: p.write_bytes(p.read_bytes()[:100]), ["not an .npz file"]),
    (lambda p: savez(p, **dict(a_meta(), mesh=np.array([None], dtype=object))),
     ["mesh", "pickled"]),
    (lambda p: savez(p, **dict(a_meta(), format_version=4)), ["format_version 4"]),
    (lambda p: savez(p, **{k: v for k, v in a_meta().items() if k != "format_version"}),
     ["lacks format_version"]),
    (lambda p: savez(p, **{k: v for k, v in a_meta().items() if k != "grid"}),
     ["lacks grid"]),
    (lambda p: savez(p, **dict(a_meta(), segments=np.zeros((4, 2)))),
     ["segments has shape (4, 2), expected (nseg, 2, 2)"]),
    (lambda p: savez(p, **dict(a_meta(), dt=np.array([1e-5, 2e-5]))),
     ["dt has shape (2,), expected ()"]),
    (lambda p: savez(p, **dict(a_meta(), mesh=3.0)), ["mesh has dtype float64, expected str"]),
])
def test_read_meta_names_the_file_and_the_problem(folder, change, words):
    path = folder / "meta.npz"
    change(path)
    expect([str(path)] + words, mill.read_meta, folder)


@pytest.mark.parametrize("change, words", [
    (dict(x=np.zeros((5, 2))), ["x has shape (5, 2), expected (n, 2) with n = 3 as in meta.npz"]),
    (dict(stress=np.zeros((0, 2, 2))), ["stress has shape (0, 2, 2)", "m = 2"]),
    (dict(contact_i=np.array([0])), ["contact_i has shape (1,), expected (q,) with q = 2"]),
    (dict(contact_kind=np.array([0.0, 1.0])), ["contact_kind has dtype float64, expected int"]),
    (dict(n_contacts=3), ["n_contacts is 3 but it holds 2 contacts"]),
    (dict(step=None), ["lacks step"]),
])
def test_read_frame_checks_keys_types_and_shapes_against_meta(folder, change, words):
    meta = mill.read_meta(folder)
    frame = {k: v for k, v in dict(a_frame(), **change).items() if v is not None}
    path = folder / "frame_00000.npz"
    savez(path, **frame)
    expect([str(path)] + words, mill.read_frame, path, meta)


def test_read_frame_of_a_missing_or_damaged_file(folder):
    meta = mill.read_meta(folder)
    path = folder / "frame_00001.npz"
    expect([str(path), "does not exist"], mill.read_frame, path, meta)
    mill.write_frame(folder, 1, a_frame(1))
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    expect([str(path), "corrupt"], mill.read_frame, path, meta)


# ------------------------------------------------------------- version 2 ---

def test_frames_hold_every_observable_with_its_unit():
    assert set(mill.OBSERVABLE_KEYS) == set(mill.OBSERVABLES)
    for key, (unit, _) in mill.OBSERVABLES.items():
        kind, shape, meaning = mill.FRAME_KEYS[key]
        assert kind is float and shape == () and unit in meaning, (key, meaning)


def as_version_1(folder):
    """Rewrite a version-2 folder as version 1 wrote it: format_version 1,
    frames without the observables added in version 2."""
    with np.load(folder / "meta.npz") as m:
        savez(folder / "meta.npz", **dict({k: m[k] for k in m.files}, format_version=1))
    for path in mill.list_frames(folder):
        with np.load(path) as f:
            savez(path, **{k: f[k] for k in f.files if k in mill.frame_keys(1)})


def test_a_version_1_folder_reads_without_the_observables(folder):
    mill.write_frame(folder, 0, a_frame(0))
    as_version_1(folder)
    meta = mill.read_meta(folder)
    assert meta["format_version"] == 1
    frame = mill.read_frame(folder / "frame_00000.npz", meta)
    assert set(frame) == set(mill.FRAME_KEYS) - {"motor_torque", "power", "com_x", "com_y",
                                                 "angle_com", "angle_surface", "free_flight",
                                                 "co_rotating"} - set(mill.SPECIES_OBSERVABLES)
    assert frame["kinetic_energy"] == 1.0       # version 1 had the energies
    # Version 2 frames in a version-2 folder must hold them all.
    path = folder / "frame_00001.npz"
    savez(path, **{k: v for k, v in a_frame(1).items() if k != "power"})
    expect([str(path), "lacks power (format version 2)"], mill.read_frame, path,
           dict(meta, format_version=2))
    # Only the current version is written.
    expect(["format_version 1", f"only format_version {mill.FORMAT_VERSION}"], mill.write_meta,
           folder, dict(a_meta(), format_version=1))


def a_summary(k=3):
    keys = mill.OBSERVABLE_KEYS
    return dict(format_version=mill.FORMAT_VERSION, window=np.array([1.0, 2.0]), frames=31,
                blocks=10, observables=np.array(keys), mean=np.arange(len(keys)) + 0.5,
                standard_error=np.full(len(keys), 0.1), regime="cascading",
                mixing=np.array([[0.0, 0.0, 0.1], [1.0, 0.3, 0.95]]), mixing_turns=0.25)


def test_summary_round_trip_and_absence(folder):
    assert mill.read_summary(folder) is None
    path = mill.write_summary(folder, a_summary())
    assert path == os.path.join(folder, "summary.npz")
    summary = mill.read_summary(folder)
    assert summary["regime"] == "cascading" and summary["frames"] == 31
    assert summary["averages"]["power"] == (1.5, 0.1)
    assert list(summary["averages"]) == list(mill.OBSERVABLE_KEYS)
    savez(path, **dict(a_summary(), format_version=1))
    expect([path, "format_version 1"], mill.read_summary, folder)
    savez(path, **{k: v for k, v in a_summary().items() if k != "regime"})
    expect([path, "lacks regime"], mill.read_summary, folder)


def a_row(name, froude):
    row = {key: 0.0 for key, (kind, _) in mill.SWEEP_COLUMNS.items() if kind is float}
    row.update(run=name, froude=froude, grains=7, regime="at rest", angle_surface_mean=np.nan,
               scene=name, start=0, seed=3, starts=1, top_wear_face="")
    return row


def without_columns(path, columns):
    """Rewrite the sweep.csv at ``path`` without ``columns``, as a sweep
    written before they were added."""
    header, *lines = open(path).read().splitlines()
    drop = [header.split(",").index(key) for key in columns]
    keep = lambda line: ",".join(v for k, v in enumerate(line.split(",")) if k not in drop)
    open(path, "w").write("\n".join(keep(line) for line in [header] + lines) + "\n")


def test_a_sweep_table_older_than_repeats_reads_as_one_start_per_scene(tmp_path):
    rows = [a_row("froude0.1_fill0.2", 0.1), a_row("froude1_fill0.2", 1.0)]
    without_columns(mill.write_sweep(tmp_path, rows), mill.SWEEP_REPEAT_COLUMNS)
    table = mill.read_sweep(tmp_path)
    assert list(table["scene"]) == list(table["run"]) == ["froude0.1_fill0.2", "froude1_fill0.2"]
    assert list(table["start"]) == [0, 0] and list(table["starts"]) == [1, 1]
    assert list(table["seed"]) == [-1, -1]


def test_sweep_table_round_trip_and_its_errors(tmp_path):
    rows = [a_row("froude0.1_fill0.2", 0.1), a_row("froude1_fill0.2", 1.0)]
    path = mill.write_sweep(tmp_path, rows)
    lines = open(path).read().splitlines()
    assert lines[0].split(",") == list(mill.SWEEP_COLUMNS) and len(lines) == 3
    table = mill.read_sweep(tmp_path)
    assert list(table["run"]) == ["froude0.1_fill0.2", "froude1_fill0.2"]
    np.testing.assert_array_equal(table["froude"], [0.1, 1.0])
    assert table["grains"].dtype.kind == "i" and list(table["regime"]) == ["at rest"] * 2
    assert np.isnan(table["angle_surface_mean"]).all()
    with pytest.raises(mill.ResultError, match="differ from SWEEP_COLUMNS in regime"):
        mill.write_sweep(tmp_path, [{k: v for k, v in rows[0].items() if k != "regime"}])
    text = open(path).read()
    open(path, "w").write(text.replace(",7,", ",seven,", 1))
    expect([path, "line 2", "grains 'seven' is not an int"], mill.read_sweep, tmp_path)
    open(path, "w").write(text.replace("froude,", "speed,", 1))
    expect([path, "lacks the column froude"], mill.read_sweep, tmp_path)
    os.remove(path)
    expect([path, "cannot read"], mill.read_sweep, tmp_path)


# ------------------------------------------------------------- version 3 ---

def as_version_2(folder):
    """Rewrite a folder as version 2 wrote it: no species in meta.npz, no
    mixing observables in the frames, a summary without the mixing curve."""
    with np.load(folder / "meta.npz") as m:
        savez(folder / "meta.npz", **dict({k: m[k] for k in m.files
                                           if k not in mill.SPECIES_KEYS}, format_version=2))
    for path in mill.list_frames(folder):
        with np.load(path) as f:
            savez(path, **{k: f[k] for k in f.files if k in mill.frame_keys(2)})
    path = folder / "summary.npz"
    if path.exists():
        with np.load(path) as s:
            savez(path, **dict({k: s[k] for k in s.files if k not in ("mixing", "mixing_turns")},
                               format_version=2))


def test_a_version_2_folder_reads_as_one_species(folder):
    mill.write_frame(folder, 0, a_frame(0))
    mill.write_summary(folder, a_summary())
    as_version_2(folder)
    meta = mill.read_meta(folder)
    assert meta["format_version"] == 2 and meta["layout"] == "mixed"
    np.testing.assert_array_equal(meta["species"], np.zeros(N, dtype=int))
    np.testing.assert_array_equal(meta["species_spec"], [[3e-3, 3e-3, 2500.0, 1.0]])
    scene = mill.Scene.from_meta(meta)
    np.testing.assert_array_equal(scene.grain_density, np.full(N, 2500.0))
    frame = mill.read_frame(folder / "frame_00000.npz", meta)
    assert set(frame) == set(mill.FRAME_KEYS) - set(mill.SPECIES_OBSERVABLES)
    summary = mill.read_summary(folder)
    assert summary["mixing"].shape == (0, 3) and np.isnan(summary["mixing_turns"])
    assert summary["averages"]["power"] == (1.5, 0.1)
    # A version-3 frame must hold the mixing observables.
    path = folder / "frame_00001.npz"
    savez(path, **{k: v for k, v in a_frame(1).items() if k != "mixing_index"})
    expect([str(path), "lacks mixing_index (format version 3)"], mill.read_frame, path,
           dict(meta, format_version=3))


def test_species_in_meta_round_trip_and_are_checked(folder):
    species = np.array([0, 1, 1])
    spec = np.array([[2e-3, 3e-3, 2500.0, 1 / 3], [1e-3, 1.5e-3, 7500.0, 2 / 3]])
    mill.write_meta(folder, dict(a_meta(), species=species, species_spec=spec, layout="side"))
    scene = mill.read_scene(folder)
    np.testing.assert_array_equal(scene.species, species)
    np.testing.assert_array_equal(scene.grain_density, [2500.0, 7500.0, 7500.0])
    assert scene.layout == "side"
    expect(["species has shape (2,), expected (n,) with n = 3"], mill.write_meta, folder,
           dict(a_meta(), species=np.array([0, 1]), species_spec=spec))


@pytest.mark.parametrize("columns", [mill.SWEEP_SPECIES_COLUMNS, mill.SWEEP_LAW_COLUMNS,
                                     mill.SWEEP_COLLISION_COLUMNS, mill.SWEEP_HEAT_COLUMNS],
                         ids=["species", "law", "collisions", "heat"])
def test_a_sweep_table_older_than_its_columns_reads_them_as_nan(tmp_path, columns):
    """A sweep.csv written before the species' (the law's, the collisions')
    columns: NaN, and "" for the collisions' most worn face."""
    rows = [a_row("froude0.1_fill0.2", 0.1)]
    without_columns(mill.write_sweep(tmp_path, rows), columns)
    table = mill.read_sweep(tmp_path)
    for key in columns:
        if mill.SWEEP_COLUMNS[key][0] is str:
            assert (table[key] == "").all(), key
        else:
            assert np.isnan(table[key]).all(), key
    assert table["power_mean"][0] == 0.0 and table["froude"][0] == 0.1


def test_the_reference_restitution_is_the_one_that_set_the_dashpot():
    """sweep.csv's restitution: the e of a scene's kn and gn at the
    reference impact (1 m/s, two grains of the mean mass of its species),
    which millRun's --restitution sets gn from."""
    import millRun
    for e in (0.2, 0.5, 0.95):
        scene, _ = millRun.build_scene(millRun.parse_args(["--grains", "10", "--restitution",
                                                           str(e)]))
        assert mill.reference_restitution(scene) == pytest.approx(e, rel=1e-6)
