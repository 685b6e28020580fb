"""CI-sized smoke runs of the benchmarks, so they do not rot. No timing assertions."""

import numpy as np
import pytest

from benchmarks import planner_step


def test_planner_step_benchmark_runs(tmp_path, capsys):
    out = tmp_path / "r.md"
    png = tmp_path / "r.png"
    assert planner_step.main(["--steps", "3", "--sizes", "60", "--out", str(out),
                              "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = out.read_text()
    assert "| 60x60 | lookahead | 3 |" in text and "| 60x60 | lookahead-paper | 3 |" in text
    assert "machine:" in text and "command:" in text


_TINY_MISSION = """
[mission]
name = "tiny"
time_budget_s = 600.0

[scene]
generator = "blobs"
seed = 3
width_m = 30.0
height_m = 24.0
cell_m = 1.0
n_blobs = 2
n_targets = 3

[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0

[[vehicles]]
id = 1
start = [5.0, 2.5]

[[vehicles]]
id = 2
start = [15.0, 2.5]

[[vehicles]]
id = 3
start = [25.0, 2.5]
"""


def test_lossy_links_benchmark_runs(tmp_path, capsys):
    from benchmarks import lossy_links

    mission = tmp_path / "tiny.toml"
    mission.write_text(_TINY_MISSION)
    out, png = tmp_path / "r.md", tmp_path / "r.png"
    argv = ["--scenes", str(mission), "--drops", "0,0.5,1", "--latencies", "0,0.2",
            "--seeds", "1", "--jobs", "1", "--out", str(out), "--plot", str(png)]
    assert lossy_links.main(argv) == 0
    text = out.read_text()
    assert "machine:" in text and "command:" in text
    rows = [line for line in text.splitlines() if line.startswith("| tiny |")]
    assert len(rows) == 5  # drop 0 and 0.5 at two latencies, drop 1 once
    assert "100% loss" in text and "50% drop + 0.2 s" in text
    assert png.stat().st_size > 0


def test_sim_throughput_benchmark_runs(tmp_path):
    from benchmarks import sim_throughput

    (tmp_path / "tiny.toml").write_text(_TINY_MISSION)
    out = tmp_path / "r.md"
    assert sim_throughput.main(["--scenes", "tiny", "--missions-dir", str(tmp_path),
                                "--repeats", "1", "--out", str(out)]) == 0
    text = out.read_text()
    assert "| tiny | 3 |" in text and "speed-up" in text and "machine:" in text


@pytest.mark.integration
def test_full_stack_benchmark_runs(tmp_path):
    from benchmarks import full_stack

    (tmp_path / "tiny.toml").write_text(_TINY_MISSION)
    out = tmp_path / "r.md"
    png = tmp_path / "r.png"
    assert full_stack.main(["--mission", str(tmp_path / "tiny.toml"), "--speedups", "10",
                            "--out", str(out), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = out.read_text()
    assert text.count("| 10 | ") == 4  # three vehicles' streams and the run's summary
    assert "3/3" in text


@pytest.mark.integration
def test_full_stack_terrain_benchmark_runs(tmp_path):
    from benchmarks import full_stack_terrain

    out = tmp_path / "r.md"
    assert full_stack_terrain.main(["--speedups", "10", "--runs", "1", "--side-m", "40",
                                    "--targets", "2", "--budget-s", "300",
                                    "--out", str(out)]) == 0
    text = out.read_text()
    assert text.count("| 10 | 301 | ") == 4  # three vehicles' streams and the run's summary
    assert "2/2" in text


@pytest.mark.integration
def test_demo_bus_benchmark_runs(tmp_path):
    from benchmarks import demo_bus

    (tmp_path / "tiny.toml").write_text(_TINY_MISSION)
    out = tmp_path / "r.md"
    assert demo_bus.main(["--mission", str(tmp_path / "tiny.toml"), "--runs", "1",
                          "--out", str(out)]) == 0
    text = out.read_text()
    assert "| zenoh | 1 | " in text and "| memory | 1 | " in text
    assert "Zenoh / memory" in text


@pytest.mark.integration
def test_scale_benchmark_runs(tmp_path):
    from benchmarks import scale

    out = tmp_path / "r.md"
    assert scale.main(["--vehicles", "2", "--search-s", "10", "--map-m", "30",
                       "--speedup", "10", "--out", str(out)]) == 0
    text = out.read_text()
    assert "| 2 | 30 m | 2/2 |" in text


@pytest.mark.integration
def test_soak_benchmark_runs(tmp_path):
    from benchmarks import soak

    out = tmp_path / "r.md"
    assert soak.main(["--hours", "0.01", "--speedup", "10", "--every-s", "0.5",
                      "--out", str(out)]) == 0
    text = out.read_text()
    assert "RSS slope" in text and "vehicle-sim processes alive after the run: 0" in text


def test_endgame_choice_benchmark_runs(tmp_path):
    from benchmarks import endgame_choice

    (tmp_path / "tiny.toml").write_text(_TINY_MISSION)
    out = tmp_path / "r.md"
    assert endgame_choice.main(["--scenes", "tiny", "--missions-dir", str(tmp_path),
                                "--seeds", "0:2", "--vehicles", "1", "--jobs", "1",
                                "--out", str(out)]) == 0
    text = out.read_text()
    assert "machine:" in text and "| tiny | 1 | path m |" in text and "shorter on" in text


def test_find_all_seeds_benchmark_runs(tmp_path):
    from benchmarks import find_all_seeds

    (tmp_path / "tiny.toml").write_text(_TINY_MISSION)
    out = tmp_path / "r.md"
    assert find_all_seeds.main(["--scenes", "tiny", "--missions-dir", str(tmp_path),
                                "--seeds", "0:2", "--vehicles", "1", "--jobs", "1",
                                "--extra", "tiny:1:spiral", "--out", str(out)]) == 0
    text = out.read_text()
    assert "machine:" in text and "| tiny | 1 | path m | **lookahead** |" in text
    assert "| tiny | 1 | path m | zigzag |" in text and "| tiny | 1 | path m | spiral |" in text
    assert "| ours − this |" in text
    zigzag = next(r for r in text.splitlines() if r.startswith("| tiny | 1 | path m | zigzag |"))
    assert " ± " in zigzag.split("|")[7]  # the paired difference over the 2 seeds


def test_the_paired_difference_is_the_mean_and_its_standard_error():
    from benchmarks.find_all_seeds import _paired_difference

    # mean -20, sample sd 10, standard error 10 / sqrt(3) = 5.8
    assert _paired_difference(np.array([-10.0, -20.0, -30.0])) == "-20 ± 6"
    assert _paired_difference(np.array([5.0])) == "—"


def test_find_all_seeds_names_a_bad_extra_cell():
    from benchmarks import find_all_seeds

    with pytest.raises(SystemExit, match="--extra: expected scene:vehicles:planner"):
        find_all_seeds.parse_extra("scene3:1")


def test_suite_time_benchmark_runs(tmp_path):
    from benchmarks import suite_time

    (tmp_path / "tiny.toml").write_text(_TINY_MISSION)
    out = tmp_path / "r.md"
    assert suite_time.main(["--scenes", str(tmp_path / "tiny.toml"), "--planners",
                            "zigzag,lookahead", "--tables", "single,multi", "--jobs", "1",
                            "--out", str(out)]) == 0
    text = out.read_text()
    assert "machine:" in text and "| zigzag | 2 |" in text and "| lookahead | 2 |" in text
    assert "no verdict" in text  # a part of the suite is not the goal's suite


def test_suite_time_names_an_empty_selection():
    from benchmarks import suite_time

    with pytest.raises(SystemExit, match="--planners/--tables: no case"):
        suite_time.main(["--planners", "no-such-planner"])


@pytest.mark.parametrize("text", ["20", "a:b", "30:20"])
def test_a_bad_seed_span_is_named_with_what_was_expected(text, capsys):
    from benchmarks import find_all_seeds

    with pytest.raises(SystemExit) as exc:
        find_all_seeds.main(["--seeds", text])
    assert exc.value.code == 2
    assert "argument --seeds: expected first" in capsys.readouterr().err
