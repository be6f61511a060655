"""Errors: the CLI's one-line text as ValueError / OSError / RuntimeError; bad arrays refused with a message."""

import numpy as np
import pytest
from conftest import KITTI

import halflow

B = KITTI / "000001.bin"


def cli_error(cli, *args):
    """The message of `halflow ARGS` failing (its last stderr line, less `error: `)."""
    p = cli(*args, check=False)
    assert p.returncode == 1, p.stderr
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("error: "), line
    return line[len("error: "):]


def test_file_errors_carry_the_cli_text(cli, tmp_path):
    missing = tmp_path / "missing.bin"
    with pytest.raises(FileNotFoundError) as e:
        halflow.read_cloud(missing)
    assert str(e.value) == cli_error(cli, "flow", missing, B, "-o", tmp_path / "o.npy")

    short = tmp_path / "short.bin"
    short.write_bytes(b"\0" * 1001)
    with pytest.raises(ValueError) as e:
        halflow.read_cloud(short)
    assert str(e.value) == cli_error(cli, "flow", short, B, "-o", tmp_path / "o.npy")
    assert "1001" in str(e.value) and str(short) in str(e.value)

    odd = tmp_path / "cloud.xyz"
    odd.write_text("1 2 3\n")
    with pytest.raises(ValueError) as e:
        halflow.read_cloud(odd)
    assert str(e.value) == cli_error(cli, "flow", odd, B, "-o", tmp_path / "o.npy")


def test_engine_errors_carry_the_cli_text(cli, tmp_path):
    args = ("flow", KITTI / "000000.bin", B, "-o", tmp_path / "o.npy")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError) as e:
        halflow.Engine(bad)
    assert str(e.value) == cli_error(cli, *args, "--weights", bad)
    with pytest.raises(FileNotFoundError) as e:
        halflow.Engine(tmp_path / "none.safetensors")
    assert str(e.value) == cli_error(cli, *args, "--weights", tmp_path / "none.safetensors")
    with pytest.raises(ValueError) as e:
        halflow.Engine(preset="100")
    assert str(e.value) == cli_error(cli, *args, "--preset", "100")
    with pytest.raises(RuntimeError) as e:
        halflow.Engine(adapter="no-such-adapter")
    assert str(e.value) == cli_error(cli, *args, "--adapter", "no-such-adapter")


def test_convert_errors_carry_the_cli_text(cli, tmp_path):
    missing = tmp_path / "model.ckpt"
    with pytest.raises((OSError, ValueError)) as e:
        halflow.convert(missing, tmp_path / "w.safetensors")
    assert str(e.value) == cli_error(cli, "convert", missing, "-o", tmp_path / "w.safetensors")
    assert not (tmp_path / "w.safetensors").exists()


def test_a_region_with_too_few_points_gives_the_cli_text(small_engine, cli, tmp_path):
    behind = np.random.default_rng(0).uniform(-10, 10, (500, 3)).astype(np.float32)
    behind[:, 2] = -np.abs(behind[:, 2]) - 1  # all behind the sensor (network frame: z forward)
    np.save(tmp_path / "a.npy", behind)
    with pytest.raises(ValueError) as e:
        small_engine.scan_flow(behind, behind, frame="net")
    ours = str(e.value)
    assert ours.startswith("PC1: only 0 of 500 points are inside the region"), ours
    assert "read in the net frame, they span" in ours and "z -11.0..-1.0 m" in ours, ours
    # The CLI says the same of the file, then its options.
    line = cli_error(cli, "flow", tmp_path / "a.npy", tmp_path / "a.npy", "--preset", "4096", "-o", tmp_path / "o.npy")
    assert line.startswith(f"{tmp_path / 'a.npy'}: {ours.removeprefix('PC1: ')}: try --frame"), line


def test_an_automatic_ground_height_without_a_ground_gives_the_cli_text(small_engine, cli, tmp_path):
    rng = np.random.default_rng(5)
    air = np.column_stack([rng.uniform(3, 25, 20000), rng.uniform(-10, 10, 20000), rng.uniform(-4, 3, 20000)])
    air = air.astype(np.float32)
    np.save(tmp_path / "air.npy", air)
    with pytest.raises(ValueError) as e:
        small_engine.scan_flow(air, air, region=halflow.Region(ground_height="auto"))
    ours = str(e.value)
    assert ours.startswith("PC1: the automatic ground height found no ground"), ours
    line = cli_error(cli, "flow", tmp_path / "air.npy", tmp_path / "air.npy", "--frame", "velodyne",
                     "--ground-height", "auto", "--preset", "4096", "-o", tmp_path / "o.npy")
    assert line == f"{tmp_path / 'air.npy'}: {ours.removeprefix('PC1: ')}", line
    # Odometry needs one height for the whole sequence.
    with pytest.raises(ValueError, match="ground_height='auto' is for scan_flow"):
        halflow.Odometry(small_engine, region=halflow.Region(ground_height="auto"))
    with pytest.raises(ValueError, match="ground_height: expected a height in metres or 'auto'"):
        halflow.Region(ground_height="high")


def test_wrong_arrays_are_refused_with_a_message(small_engine):
    good = np.zeros((100, 3), np.float32)
    cases = [
        ([[0.0, 0.0, 0.0]] * 10, "expected a numpy array"),
        (np.zeros((100, 2), np.float32), "got (100, 2)"),
        (np.zeros(300, np.float32), "got (300,)"),
        (np.zeros((10, 10, 3), np.float32), "got (10, 10, 3)"),
        (np.zeros((100, 3), np.int64), "float32 or float64"),
        (np.zeros((100, 3), bool), "float32 or float64"),
        (np.zeros((100, 3), ">f4"), "float32 or float64"),
        (np.frombuffer(b"\0" * 1201, np.uint8)[1:].view(np.float32).reshape(100, 3), "not aligned"),
        (np.zeros((0, 3), np.float32), "PC1 has no points"),
        (np.full((100, 3), np.nan, np.float32), "PC1 has non-finite"),
    ]
    for bad, text in cases:
        with pytest.raises(ValueError, match=None) as e:
            small_engine.flow(bad, good)
        assert text in str(e.value), (text, str(e.value))
        assert str(e.value).startswith(("pc1", "PC1")), str(e.value)
    with pytest.raises(ValueError, match="pc2: expected float32"):
        small_engine.scan_flow(good, good.astype(np.int32))
    with pytest.raises(ValueError, match="as-given input needs exactly 4096 points per cloud, got 100 and 100"):
        small_engine.flow(good + 1, good + 1, as_given=True)
    with pytest.raises(ValueError, match="all 100 points have non-finite"):
        small_engine.scan_flow(np.full((100, 3), np.inf, np.float32), good)
    with pytest.raises(ValueError, match='frame "camera"'):
        small_engine.scan_flow(good, good, frame="camera")
    with pytest.raises(ValueError, match='solver "icp"'):
        halflow.Odometry(small_engine, solver="icp")
    with pytest.raises(ValueError, match="calib"):
        halflow.Odometry(small_engine, calib=np.eye(3))
    with pytest.raises(FileNotFoundError):
        halflow.Odometry(small_engine, calib="no-calib.txt")
    with pytest.raises(ValueError, match="scan has no points"):
        halflow.Odometry(small_engine).push(np.zeros((0, 3), np.float32))


def test_arrays_are_read_in_place_when_their_layout_allows(small_engine):
    rng = np.random.default_rng(1)
    wide = rng.uniform(-10, 10, (6000, 4)).astype(np.float32)
    wide[:, 2] = np.abs(wide[:, 2]) + 1
    contiguous = np.ascontiguousarray(wide[:, :3])
    assert halflow.Engine._borrows(contiguous)
    for other in (wide, wide[:, :3], contiguous.astype(np.float64), np.asfortranarray(contiguous)):
        assert not halflow.Engine._borrows(other)
    # Every layout gives the same bits as the borrowed one.
    ref = small_engine.flow(contiguous, contiguous + 0.2, seed=4)
    for other in (wide, np.asfortranarray(contiguous), contiguous.astype(np.float64)):
        r = small_engine.flow(other, contiguous + 0.2, seed=4)
        assert np.array_equal(r.flow, ref.flow) and np.array_equal(r.rows, ref.rows)
    # A read-only array is fine (nothing is written).
    contiguous.setflags(write=False)
    assert np.array_equal(small_engine.flow(contiguous, contiguous + 0.2, seed=4).flow, ref.flow)
