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
                stress=np.zeros((M, 2, 2)))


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
    (lambda p: savez(p, **dict(a_meta(), format_version=2)), ["format_version 2"]),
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
