"""Faults while running: a full disk mid-run and SIGTERM mid-cell, for the four commands that write.

A full disk is simulated by :func:`disk_full`: every ``os.replace`` after the first ``after`` raises
``OSError(ENOSPC)``, so the ``after + 1``-th file (or folder) that would appear does not. For each
of ``synth-scenes generate``, ``reloc train``, ``reloc score`` and ``reloc benchmark``: nothing
half-written is left (no temporary file, no truncated or mixed final file: a dataset stays in its
``.partial`` folder), the CLI prints one line naming the path and "no space left on device" and exits
2, and generate and benchmark resume to the result of a clean run. SIGTERM to the benchmark mid-cell
(the process, and a Ray worker) leaves the finished cells intact and the rerun computes only the rest.
"""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from reloc.benchmark import BenchmarkConfig, executors
from reloc.benchmark import main as benchmark_main
from reloc.benchmark.run import cell_path
from reloc.cli import main as reloc_cli
from reloc.io import OutputWriteError
from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset, get_renderer, make_scene
from synth_scenes.cli import main as synth_cli
from synth_scenes.generate import Terminated

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
]

NO_SPACE = "no space left on device"


@pytest.fixture(scope="module")
def gl():
    try:
        get_renderer(8, 8).render(make_scene("corridor"), make_scene("corridor").mapped_trajectory(3)[1])
    except RenderingUnavailable as e:  # pragma: no cover - machines without GL
        pytest.skip(str(e))


@pytest.fixture
def one_thread():
    import torch  # noqa: PLC0415 - only the reloc tests need it

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class DiskFull:
    """``os.replace`` that fails with ENOSPC after ``after`` calls, or when it would create a file (or folder)
    named ``name`` or its temporary file (``.NAME.*``, written when files are replaced together); ``calls``
    counts the calls since :meth:`set`. Nothing fails until :meth:`set` is called."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.after: int | None = None
        self.name: str | None = None
        self.calls = 0
        real = os.replace

        def replace(src, dst, **kwargs):
            self.calls += 1
            named = self.name is not None and (
                Path(dst).name == self.name or Path(dst).name.startswith(f".{self.name}.")
            )
            if (self.after is not None and self.calls > self.after) or named:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real(src, dst, **kwargs)

        monkeypatch.setattr(os, "replace", replace)

    def set(self, after: int | None = None, name: str | None = None) -> None:
        self.after, self.name, self.calls = after, name, 0


@pytest.fixture
def disk_full(monkeypatch):
    return DiskFull(monkeypatch)


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(Path(root).rglob("*")) if p.is_file()}


def temp_files(root: Path) -> list[str]:
    """Temporary files and folders (``.tmp-<pid>``, ``.tmp``) anywhere under ``root``."""
    return [p.relative_to(root).as_posix() for p in Path(root).rglob("*") if ".tmp" in p.name]


def one_line_error(err: str, path: Path) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(path) in lines[0] and NO_SPACE in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------------- synth-scenes generate


def small(out: Path, **kw) -> GenerateConfig:
    return GenerateConfig(family="corridor", split="test", frames=4, size=16, seed=5, out=out, progress=False, **kw)


def _check_nothing_published(tmp_path: Path, out: Path, error: OutputWriteError) -> None:
    assert error.errno == errno.ENOSPC and Path(error.filename).is_relative_to(tmp_path)
    assert isinstance(error, ValueError) and isinstance(error, OSError)
    assert not out.exists()  # no published dataset
    assert temp_files(tmp_path) == []  # no temporary file
    assert not (tmp_path / f".{out.name}.lock").exists()


def test_generate_disk_full_leaves_only_the_partial_folder_and_resumes(gl, tmp_path, disk_full):
    disk_full.set()
    ref = generate_dataset(small(tmp_path / "ref"))
    out = tmp_path / "ds"
    for name in ("000002.png", "manifest.json", "ds"):  # a frame, the completion marker, the final rename
        disk_full.set(name=name)
        with pytest.raises(OutputWriteError, match=NO_SPACE) as info:
            generate_dataset(small(out))
        _check_nothing_published(tmp_path, out, info.value)
        assert (tmp_path / "ds.partial" / "partial.json").is_file()  # still resumable
    disk_full.set()
    calls = []
    assert generate_dataset(small(out), on_frame=lambda done, total: calls.append(done)) == out
    assert calls == []  # every frame was kept
    assert tree_bytes(out) == tree_bytes(ref)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "ref"]


@pytest.mark.integration
def test_generate_disk_full_at_every_file_resumes_byte_identical(gl, tmp_path, disk_full):
    disk_full.set()
    ref = generate_dataset(small(tmp_path / "ref"))
    files = disk_full.calls  # frames, bookkeeping, poses, manifest, checksums, the final rename
    out = tmp_path / "ds"
    for after in range(files):
        disk_full.set(after=after)
        with pytest.raises(OutputWriteError, match=NO_SPACE) as info:
            generate_dataset(small(out))
        _check_nothing_published(tmp_path, out, info.value)
        disk_full.set()
        assert generate_dataset(small(out)) == out
        assert tree_bytes(out) == tree_bytes(ref), after
        assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "ref"]
        shutil.rmtree(out)


def test_generate_cli_disk_full_is_one_line_exit_2_then_resumes(gl, tmp_path, disk_full, capsys):
    argv = ["generate", "--family", "room", "--split", "test", "--frames", "3", "--size", "16", "--quiet"]
    out = tmp_path / "ds"
    disk_full.set(name="000001.png")
    assert synth_cli([*argv, "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, tmp_path)
    assert not out.exists() and (tmp_path / "ds.partial").is_dir() and temp_files(tmp_path) == []
    disk_full.set()
    assert synth_cli([*argv, "--out", str(out)]) == 0
    assert synth_cli([*argv, "--out", str(tmp_path / "ref")]) == 0
    assert tree_bytes(out) == tree_bytes(tmp_path / "ref")


# ---------------------------------------------------------------------- reloc train and score


@pytest.fixture(scope="module")
def train_data(gl, tmp_path_factory):
    root = tmp_path_factory.mktemp("fault_data")
    common = dict(family="corridor", size=32, progress=False)
    return (
        generate_dataset(GenerateConfig(split="train", frames=16, seed=0, out=root / "train", **common)),
        generate_dataset(GenerateConfig(split="test", frames=4, seed=1, out=root / "test", **common)),
    )


TRAIN = ["--preset", "tiny", "--iterations", "3", "--no-progress"]


@pytest.mark.usefixtures("one_thread")
def test_train_disk_full_is_one_line_exit_2_and_leaves_no_checkpoint(train_data, tmp_path, disk_full, capsys):
    train, _ = train_data
    ckpt = tmp_path / "m.pt"
    disk_full.set(name="m.pt")
    assert reloc_cli(["train", "--data", str(train), *TRAIN, "--out", str(ckpt)]) == 2
    one_line_error(capsys.readouterr().err, ckpt)
    assert sorted(os.listdir(tmp_path)) == []  # no checkpoint, truncated or whole, no temporary file
    disk_full.set(name="m.history.json")  # written after the checkpoint
    assert reloc_cli(["train", "--data", str(train), *TRAIN, "--out", str(ckpt)]) == 2
    one_line_error(capsys.readouterr().err, ckpt.with_suffix(".history.json"))
    assert sorted(os.listdir(tmp_path)) == []  # both files or neither: no checkpoint without its history


@pytest.mark.usefixtures("one_thread")
def test_score_disk_full_writes_none_of_its_files_and_keeps_the_old_ones(train_data, tmp_path, disk_full, capsys):
    train, test = train_data
    ckpt = tmp_path / "m.pt"
    assert reloc_cli(["train", "--data", str(train), *TRAIN, "--out", str(ckpt)]) == 0
    scores = tmp_path / "scores"
    score = ["score", "--checkpoint", str(ckpt), "--n", "3", "--m", "3", "--no-progress", "--out", str(scores)]
    assert reloc_cli([*score, "--data", str(train)]) == 0
    before = tree_bytes(scores)
    assert sorted(before) == ["ground_truth.txt", "predictions.txt", "samples.npz", "uncertainty.txt"]
    capsys.readouterr()
    for after in range(4):  # while writing each of the four files (the 1st to 4th replace: their temporary files)
        disk_full.set(after=after)
        assert reloc_cli([*score, "--data", str(test)]) == 2
        one_line_error(capsys.readouterr().err, scores)
        assert tree_bytes(scores) == before, after  # the previous scores, not a mix of old and new
        assert temp_files(tmp_path) == [], after
    disk_full.set()
    assert reloc_cli([*score, "--data", str(test)]) == 0
    assert tree_bytes(scores) != before and temp_files(tmp_path) == []


# ---------------------------------------------------------------------- reloc benchmark


def tiny(out: Path, **kw) -> BenchmarkConfig:
    """A seconds-long cell (the benchmark tests' tiny configuration, one cheap method)."""
    base = dict(
        out=str(out),
        families=("corridor",),
        seeds=(0, 1),
        image_size=32,
        train_frames=60,
        test_frames=12,
        ood_frames=4,
        iterations=15,
        samples=8,
        numbing=False,
        preset="tiny",
        methods=("hrapr",),
        method_options={"hrapr": {"radius": 0.5}},
    )
    return BenchmarkConfig(**{**base, **kw})


def comparable(cell: dict) -> str:
    """A cell without its timings (and Ray's attempt count): what must equal a clean run's."""
    return json.dumps({k: v for k, v in cell.items() if k not in ("seconds", "timings", "training", "attempts")})


def cells(out: Path) -> dict[str, dict]:
    return {p.name: json.loads(p.read_text()) for p in sorted((Path(out) / "cells").glob("*.json"))}


@pytest.fixture(scope="module")
def clean_benchmark(gl, tmp_path_factory):
    """The cells of an uninterrupted run of :func:`tiny` (seeds 0, 1, 2)."""
    torch = pytest.importorskip("torch")
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = benchmark_main(tiny(tmp_path_factory.mktemp("clean") / "bench", seeds=(0, 1, 2)))
    finally:
        torch.set_num_threads(n)
    return {name: comparable(cell) for name, cell in cells(out).items()}


class CountingCells:
    """``executors.run_cell`` that records which cells it computes (and can act before one)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, before=None) -> None:
        self.seeds: list[int] = []
        real = executors.run_cell

        def run_cell(cfg, family, seed, **kwargs):
            self.seeds.append(seed)
            if before is not None:
                before(seed)
            return real(cfg, family, seed, **kwargs)

        monkeypatch.setattr(executors, "run_cell", run_cell)


@pytest.mark.usefixtures("one_thread")
def test_benchmark_disk_full_keeps_finished_cells_and_resumes(clean_benchmark, tmp_path, disk_full, monkeypatch):
    cfg = tiny(tmp_path / "bench")
    disk_full.set(name="corridor_s1.json")
    with pytest.raises(OutputWriteError, match=NO_SPACE) as info:
        benchmark_main(cfg)
    assert info.value.filename == str(cell_path(tmp_path / "bench", "corridor", 1))
    assert list(cells(cfg.out)) == ["corridor_s0.json"] and temp_files(tmp_path) == []
    assert not (tmp_path / "bench" / "results.json").exists()
    s0 = cell_path(tmp_path / "bench", "corridor", 0)
    written = (s0.stat().st_mtime_ns, s0.read_bytes())
    disk_full.set(name="results.json")  # cell s1 is written, then results.json: tables.md does not appear either
    counting = CountingCells(monkeypatch)
    with pytest.raises(OutputWriteError, match=NO_SPACE):
        benchmark_main(cfg)
    assert counting.seeds == [1] and sorted(os.listdir(tmp_path / "bench")) == ["cells"]
    assert temp_files(tmp_path) == []
    disk_full.set()
    counting.seeds.clear()
    out = benchmark_main(cfg)
    assert counting.seeds == []  # both cells were finished
    assert (s0.stat().st_mtime_ns, s0.read_bytes()) == written  # not rewritten
    got = cells(out)
    assert {name: comparable(cell) for name, cell in got.items()} == {
        name: clean_benchmark[name] for name in ("corridor_s0.json", "corridor_s1.json")
    }
    results = json.loads((out / "results.json").read_text())
    assert [comparable(c) for c in results["cells"]] == [comparable(got[n]) for n in sorted(got)]


def test_benchmark_cli_disk_full_is_one_line_exit_2(tmp_path, disk_full, monkeypatch, capsys):
    def stub_cell(cfg, family, seed, **kwargs):  # no training: the write is what is tested
        return {"family": family, "seed": seed, "config_digest": cfg.cell_digest(), "methods": {}}

    monkeypatch.setattr(executors, "run_cell", stub_cell)
    disk_full.set(after=0)
    out = tmp_path / "bench"
    assert reloc_cli(["benchmark", "--quick", "--methods", "hrapr", "--no-numbing", "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, cell_path(out, "corridor", 0))
    assert temp_files(tmp_path) == [] and list((out / "cells").iterdir()) == []


@pytest.mark.usefixtures("one_thread")
def test_sigterm_mid_cell_keeps_finished_cells_and_the_rerun_computes_only_the_rest(
    clean_benchmark, tmp_path, monkeypatch
):
    cfg = tiny(tmp_path / "bench", seeds=(0, 1, 2))

    def terminate_at_seed_1(seed):
        if seed == 1:
            # without a handler SIGTERM would end this test process: fail instead
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL, "the benchmark does not handle SIGTERM"
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises here

    # an earlier test's library (Ray) may have left its own SIGTERM handler, which the benchmark leaves in
    # place (it installs its own only over the default): start from the default, as a fresh process does
    foreign = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        counting = CountingCells(monkeypatch, before=terminate_at_seed_1)
        with pytest.raises(Terminated):
            benchmark_main(cfg)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is gone again
    finally:
        signal.signal(signal.SIGTERM, foreign)
    assert counting.seeds == [0, 1] and list(cells(cfg.out)) == ["corridor_s0.json"] and temp_files(tmp_path) == []
    s0 = cell_path(tmp_path / "bench", "corridor", 0)
    written = (s0.stat().st_mtime_ns, s0.read_bytes())
    monkeypatch.undo()
    counting = CountingCells(monkeypatch)
    out = benchmark_main(cfg)
    assert counting.seeds == [1, 2] and (s0.stat().st_mtime_ns, s0.read_bytes()) == written
    assert {name: comparable(cell) for name, cell in cells(out).items()} == clean_benchmark


_BENCH_SCRIPT = """
import sys, torch
torch.set_num_threads(1)
sys.path.insert(0, {tests!r})
from test_faults import tiny
from reloc.benchmark import main
from synth_scenes.generate import Terminated
try:
    main(tiny(sys.argv[1], seeds=(0, 1, 2)))
except Terminated as e:
    sys.exit("terminated: " + str(e))
"""


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"the benchmark ended (rc {proc.returncode}) before it could be interrupted")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail(f"{path} did not appear")
        time.sleep(0.05)


@pytest.mark.integration
@pytest.mark.usefixtures("one_thread")
def test_sigterm_to_the_benchmark_process_resumes(clean_benchmark, tmp_path, monkeypatch):
    out = tmp_path / "bench"
    script = _BENCH_SCRIPT.format(tests=str(Path(__file__).parent))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "CVAE_RELOC_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", script, str(out)], stderr=subprocess.PIPE, text=True, env=env)
    _wait_for(cell_path(out, "corridor", 0), proc)
    proc.send_signal(signal.SIGTERM)  # while cell s1 is computed
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "terminated: terminated by signal 15" in err, err
    finished = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "cells").glob("*.json")}
    assert "corridor_s0.json" in finished and len(finished) < 3 and temp_files(tmp_path) == []
    counting = CountingCells(monkeypatch)
    benchmark_main(tiny(out, seeds=(0, 1, 2)))
    assert len(counting.seeds) == 3 - len(finished)
    assert {
        n: (p.stat().st_mtime_ns, p.read_bytes()) for n, p in ((n, out / "cells" / n) for n in finished)
    } == finished
    assert {name: comparable(cell) for name, cell in cells(out).items()} == clean_benchmark


def _ray_task_pids(title: str) -> list[int]:
    """Processes whose title (``ray::<task name>``, set while a Ray worker runs a task) starts with ``title``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if cmdline.startswith(title):
                pids.append(int(entry.name))
    return pids


@pytest.mark.integration
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the Ray worker through /proc")
def test_sigterm_to_a_ray_worker_mid_cell_is_retried_and_the_cells_equal_a_clean_run(clean_benchmark, tmp_path):
    pytest.importorskip("ray", reason="the Ray executor needs the 'distributed' extra")
    out = tmp_path / "bench"
    executor = executors.make_executor("ray", retries=1, local_cpus=2)
    killed: list[int] = []

    def watch():  # SIGTERM the worker of cell s1 once it runs it
        t0 = time.monotonic()
        while not killed and time.monotonic() - t0 < 300:
            for pid in _ray_task_pids("ray::cell corridor_s1"):
                os.kill(pid, signal.SIGTERM)
                killed.append(pid)
            time.sleep(0.05)

    import threading  # noqa: PLC0415 - only this test watches from a thread

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    benchmark_main(tiny(out, seeds=(0, 1, 2)), executor)
    watcher.join()
    assert killed, "cell s1's worker was never seen"
    got = cells(out)
    assert got["corridor_s1.json"]["attempts"] == 2 and got["corridor_s0.json"]["attempts"] == 1
    assert {name: comparable(cell) for name, cell in got.items()} == clean_benchmark
    assert temp_files(tmp_path) == []
