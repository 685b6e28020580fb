"""Scene .npz files: exact round trips and a clear SceneFileError for every bad file."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.mission import Scene, SceneFileError, load_scene, save_scene
from gcs.planner.grid import Grid

H, W, C = 6, 8, 2.5  # map is 20 m x 15 m


def _good_arrays() -> dict[str, Any]:
    rng = np.random.default_rng(0)
    return {
        "prior": rng.random((H, W)),
        "cell_size": np.float64(C),
        "targets": np.array([[0.0, 0.0], [19.99, 14.99], [3.3, 7.1]]),
        "elevation": rng.normal(size=(H, W)),
        "starts": np.array([[1.0, 1.0], [10.0, 1.0]]),
    }


def _write(tmp_path: Path, arrays: dict[str, Any], name: str = "scene.npz") -> Path:
    path = tmp_path / name
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def _assert_same(a: Scene, b: Scene) -> None:
    for attr in ("prior", "targets_xy_m", "elevation_m", "starts_xy_m"):
        x, y = getattr(a, attr), getattr(b, attr)
        if x is None or y is None:
            assert x is None and y is None, attr
        else:
            assert x.dtype == y.dtype == np.float64
            assert x.shape == y.shape and x.tobytes() == y.tobytes(), attr
    assert a.cell_m == b.cell_m
    assert a.name == b.name


def _full_scene() -> Scene:
    arrays = _good_arrays()
    return Scene(
        prior=arrays["prior"],
        cell_m=C,
        targets_xy_m=arrays["targets"],
        elevation_m=arrays["elevation"],
        starts_xy_m=arrays["starts"],
        name="tidal flat \u00e9",
    )


@pytest.mark.parametrize(
    "scene",
    [
        _full_scene(),
        Scene(prior=np.ones((1, 1)), cell_m=0.1, targets_xy_m=np.zeros((0, 2))),
        Scene(
            prior=np.arange(12, dtype=np.int64).reshape(3, 4),
            cell_m=3,
            targets_xy_m=[[11.999999, 8.999999]],
            name="ints",
        ),
    ],
)
def test_round_trip_is_exact(tmp_path: Path, scene: Scene) -> None:
    path = tmp_path / "out.npz"
    save_scene(scene, path)
    again = load_scene(path)
    _assert_same(scene, again)
    save_scene(again, tmp_path / "again.npz")
    _assert_same(scene, load_scene(str(tmp_path / "again.npz")))


def test_save_keeps_the_exact_path(tmp_path: Path) -> None:
    path = tmp_path / "scene.bin"
    save_scene(_full_scene(), path)
    assert path.is_file() and not (tmp_path / "scene.bin.npz").exists()
    _assert_same(_full_scene(), load_scene(path))


def test_load_plain_savez_file(tmp_path: Path) -> None:
    arrays = _good_arrays()
    scene = load_scene(_write(tmp_path, arrays))
    np.testing.assert_array_equal(scene.prior, arrays["prior"])
    assert scene.cell_m == C
    assert scene.grid == Grid(H, W, C)
    assert scene.grid.width_m == 20.0 and scene.grid.height_m == 15.0
    assert scene.name == ""
    assert not scene.prior.flags.writeable
    assert not scene.targets_xy_m.flags.writeable


def test_optional_arrays_may_be_absent(tmp_path: Path) -> None:
    arrays = _good_arrays()
    del arrays["elevation"], arrays["starts"]
    scene = load_scene(_write(tmp_path, arrays))
    assert scene.elevation_m is None and scene.starts_xy_m is None


def _set(key: str, value: Any) -> dict[str, Any]:
    arrays = _good_arrays()
    arrays[key] = value
    return arrays


def _drop(key: str) -> dict[str, Any]:
    arrays = _good_arrays()
    del arrays[key]
    return arrays


_NAN_PRIOR = np.ones((H, W))
_NAN_PRIOR[2, 3] = np.nan

BAD_ARRAYS = [
    (_drop("prior"), "prior", "missing required array"),
    (_drop("cell_size"), "cell_size", "missing required array"),
    (_drop("targets"), "targets", "missing required array"),
    (_set("target", np.zeros((0, 2))), "target", "unknown array; expected one of prior"),
    (_set("prior", np.ones(W)), "prior", "expected a 2-D (H, W) array"),
    (_set("prior", np.ones((H, W, 1))), "prior", "got shape (6, 8, 1)"),
    (_set("prior", np.ones((0, W))), "prior", "H, W >= 1"),
    (_set("prior", np.full((H, W), "a")), "prior", "expected an integer or float array"),
    (_set("prior", np.ones((H, W), dtype=bool)), "prior", "got dtype bool"),
    (_set("prior", np.ones((H, W), dtype=complex)), "prior", "got dtype complex128"),
    (_set("prior", np.ones((H, W), dtype=object)), "prior", "object (pickled) array"),
    (_set("prior", _NAN_PRIOR), "prior", "expected finite values"),
    (_set("prior", np.full((H, W), np.inf)), "prior", "expected finite values"),
    (_set("prior", -np.ones((H, W))), "prior", "expected values >= 0, got a minimum of -1"),
    (_set("prior", np.zeros((H, W))), "prior", "expected at least one value > 0"),
    (_set("cell_size", 0.0), "cell_size",
     "expected a positive finite number of metres, at most 1000, got 0"),
    (_set("cell_size", -2), "cell_size", "expected a positive finite number"),
    (_set("cell_size", np.nan), "cell_size", "expected finite values"),
    (_set("cell_size", np.array([2.5])), "cell_size", "expected a scalar (0-d array)"),
    (_set("cell_size", np.array("2.5")), "cell_size", "expected an integer or float array"),
    (_set("cell_size", np.True_), "cell_size", "got dtype bool"),
    (_set("targets", np.zeros(0)), "targets", "expected shape (n, 2)"),
    (_set("targets", np.zeros((3, 3))), "targets", "got shape (3, 3)"),
    (_set("targets", np.array([[20.0, 1.0]])), "targets", "expected points inside the map"),
    (_set("targets", np.array([[1.0, 15.0]])), "targets", "row 0 is [1, 15]"),
    (_set("targets", np.array([[1.0, 1.0], [1.0, -0.1]])), "targets", "row 1 is [1, -0.1]"),
    (_set("targets", np.array([[np.nan, 1.0]])), "targets", "expected finite values"),
    (_set("elevation", np.zeros((W, H))), "elevation", "expected the prior's shape (6, 8)"),
    (_set("elevation", np.full((H, W), np.nan)), "elevation", "expected finite values"),
    (_set("elevation", np.zeros((H, W), dtype=bool)), "elevation", "got dtype bool"),
    (_set("starts", np.array([[25.0, 1.0]])), "starts", "expected points inside the map"),
    (_set("starts", np.array([1.0, 1.0])), "starts", "expected shape (n, 2)"),
    (_set("name", np.array(["a", "b"])), "name", "expected a 0-d string array"),
    (_set("name", np.float64(3.0)), "name", "expected a 0-d string array"),
]


@pytest.mark.parametrize(("arrays", "field", "fragment"), BAD_ARRAYS)
def test_bad_arrays_name_the_array(
    tmp_path: Path, arrays: dict[str, Any], field: str, fragment: str
) -> None:
    if "prior" in arrays and arrays["prior"].dtype == object:
        path = tmp_path / "scene.npz"
        with open(path, "wb") as f:
            np.savez(f, allow_pickle=True, **arrays)
    else:
        path = _write(tmp_path, arrays)
    with pytest.raises(SceneFileError) as info:
        load_scene(path)
    err = info.value
    assert err.field == field
    assert err.path == path
    assert str(err).startswith(f"{path}: {field}: ")
    assert fragment in str(err)


def _text_file(path: Path) -> None:
    path.write_text("prior = [[1, 2], [3, 4]]\n")


def _empty_file(path: Path) -> None:
    path.write_bytes(b"")


def _npy_file(path: Path) -> None:
    with open(path, "wb") as f:
        np.save(f, np.ones((2, 2)))


def _truncated_zip(path: Path) -> None:
    with open(path, "wb") as f:
        np.savez(f, **_good_arrays())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _zip_of_text(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("prior.npy", "not an array")


def _pickle_file(path: Path) -> None:
    path.write_bytes(pickle.dumps({"prior": [1, 2]}))


@pytest.mark.parametrize(
    ("make", "field", "fragment"),
    [
        (_text_file, "file", "expected a .npz archive"),
        (_empty_file, "file", "expected a .npz archive"),
        (_npy_file, "file", "got a single .npy array"),
        (_truncated_zip, "file", "expected a .npz archive"),
        (_zip_of_text, "prior", "could not be read"),
        (_pickle_file, "file", "expected a .npz archive"),
    ],
)
def test_bad_files_give_scene_file_error(
    tmp_path: Path, make: Any, field: str, fragment: str
) -> None:
    path = tmp_path / "scene.npz"
    make(path)
    with pytest.raises(SceneFileError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"{path}: {field}: ")
    assert fragment in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.npz"
    with pytest.raises(SceneFileError) as info:
        load_scene(path)
    assert str(info.value) == f"{path}: file: file not found"


def test_directory(tmp_path: Path) -> None:
    with pytest.raises(SceneFileError) as info:
        load_scene(tmp_path)
    assert str(info.value).startswith(f"{tmp_path}: file: expected a .npz file")


def test_error_format_and_attributes() -> None:
    err = SceneFileError("maps/a.npz", "prior", "expected values >= 0")
    assert str(err) == "maps/a.npz: prior: expected values >= 0"
    assert (err.path, err.field, err.reason) == ("maps/a.npz", "prior", "expected values >= 0")
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"prior": np.zeros((2, 2))}, "prior: expected at least one value > 0"),
        ({"cell_m": -1.0}, "cell_m: expected a positive finite number"),
        ({"targets_xy_m": np.array([[5.0, 0.0]])}, "targets_xy_m: expected points inside"),
        ({"elevation_m": np.zeros((3, 3))}, "elevation_m: expected the prior's shape"),
        ({"starts_xy_m": np.zeros(2)}, "starts_xy_m: expected shape (n, 2)"),
        ({"name": 3}, "name: expected a string"),
    ],
)
def test_scene_constructor_checks(kwargs: dict[str, Any], fragment: str) -> None:
    base: dict[str, Any] = {
        "prior": np.ones((2, 2)),
        "cell_m": 1.0,
        "targets_xy_m": np.zeros((0, 2)),
    }
    with pytest.raises(ValueError) as info:
        Scene(**{**base, **kwargs})
    assert str(info.value).startswith(fragment)


def test_scene_copies_its_inputs() -> None:
    prior = np.ones((2, 2))
    scene = Scene(prior=prior, cell_m=1.0, targets_xy_m=np.zeros((0, 2)))
    prior[0, 0] = 5.0
    assert scene.prior[0, 0] == 1.0
    with pytest.raises(ValueError):
        scene.prior[0, 0] = 2.0
