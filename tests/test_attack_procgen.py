"""What an adversarial user found on the Procgen side: each test fails on the code before its fix.

- `gendgrl-dataset convert SRC SRC --overwrite` (or a store folder above SRC) deleted the raw episodes;
- `--overwrite` onto any non-empty folder that is not a store (a typo'd `data/`) deleted it;
- after `fit`, SIGTERM was a no-op (Lightning's flag-only notifier was restored): a scheduler's signal
  during the final evaluation was ignored and the run exited 0;
- zero/negative/non-integer batch size, steps per epoch, validation episodes/envs/interval and `threads`
  failed with tracebacks deep in the loader or a callback (or, `steps_per_epoch=0`, meant a full pass).
"""

from __future__ import annotations

import os
import signal

import lightning as L
import pytest
import torch
from tiny_runs import tiny_config

from gendgrl.callbacks.preemption import Preemption
from gendgrl.data import cli
from gendgrl.data.synthetic import write_synthetic_episodes
from gendgrl.train import ConfigError, train


@pytest.fixture
def raw(tmp_path):
    src = tmp_path / "procgen" / "miner"
    write_synthetic_episodes(src, num_episodes=3, levels=3, min_len=3, max_len=5)
    return src


@pytest.mark.parametrize("where", ["same", "parent"])
def test_a_store_folder_at_or_above_the_source_is_refused_and_the_episodes_stay(raw, where, capsys):
    store = raw if where == "same" else raw.parent
    before = sorted(p.name for p in raw.iterdir())
    assert cli.main(["convert", str(raw), str(store), "--overwrite"]) == 2
    assert "would delete the episode files" in capsys.readouterr().err
    assert sorted(p.name for p in raw.iterdir()) == before


def test_overwrite_refuses_a_folder_that_is_not_a_store(raw, tmp_path, capsys):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "notes.txt").write_text("keep me")
    assert cli.main(["convert", str(raw), str(precious), "--overwrite"]) == 2
    assert "is not an episode store (no meta.json)" in capsys.readouterr().err
    assert (precious / "notes.txt").read_text() == "keep me"


def test_overwrite_still_replaces_a_store_and_fills_an_empty_folder(raw, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["convert", str(raw), str(empty), "--overwrite"]) == 0
    assert cli.main(["convert", str(raw), str(empty), "--overwrite"]) == 0
    assert (empty / "meta.json").is_file()


class _Tiny(L.LightningModule):
    def __init__(self):
        super().__init__()
        self.layer = torch.nn.Linear(2, 1)

    def training_step(self, batch, batch_idx):
        return self.layer(batch[0]).sum()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def _mine(signum, frame):  # a handler installed before fit (a launcher's, or the default one)
    pass


def test_after_fit_the_signal_handlers_from_before_fit_are_back(tmp_path):
    data = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.randn(4, 2)), batch_size=2)
    previous = signal.signal(signal.SIGUSR1, _mine)
    try:
        before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGUSR1)}
        trainer = L.Trainer(
            max_epochs=1, callbacks=[Preemption(tmp_path)], logger=False, enable_checkpointing=False,
            enable_progress_bar=False, enable_model_summary=False,
        )  # fmt: skip
        trainer.fit(_Tiny(), data)
        # before the fix SIGTERM was Lightning's notifier here: only a flag, the final evaluation went on
        assert {s: signal.getsignal(s) for s in before} == before
    finally:
        signal.signal(signal.SIGUSR1, previous)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("dataset.steps_per_epoch=0", r"dataset.steps_per_epoch=0: must be an integer >= 1 \(.*or null"),
        ("dataset.steps_per_epoch=-5", "dataset.steps_per_epoch=-5: must be an integer >= 1"),
        ("dataset.batch_size=0", "dataset.batch_size=0: must be an integer >= 1"),
        ("callbacks.online_evaluation.episodes=0", "callbacks.online_evaluation.episodes=0: must be"),
        ("callbacks.online_evaluation.num_envs=-1", "callbacks.online_evaluation.num_envs=-1: must be"),
        ("callbacks.online_evaluation.every_n_epochs=0", "every_n_epochs=0: must be an integer >= 1"),
        ("threads=abc", r"threads='abc': must be an integer >= 1 .*, or null"),
    ],
)
def test_bad_counts_fail_before_any_work(tmp_path, override, message):
    with pytest.raises(ConfigError, match=message):
        train(tiny_config(tmp_path, override))
    assert not (tmp_path / "data").exists() and not (tmp_path / "run").exists()


def test_a_removed_online_evaluation_callback_is_not_a_bad_count(tmp_path):
    from gendgrl.config_checks import check_run_config

    check_run_config(tiny_config(tmp_path, "callbacks.online_evaluation=null"))
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize("case", ["empty", "missing", "corrupt"])
def test_report_on_unreadable_folders_is_one_line_and_exit_2(tmp_path, case, capsys):
    from gendgrl.report import main as report_main

    root = tmp_path / "sweep"
    if case != "missing":
        root.mkdir()
    if case == "corrupt":  # results.json is written atomically: this one was edited or damaged
        (root / "run").mkdir()
        (root / "run" / "results.json").write_text('{"trunc')
    with pytest.raises(SystemExit) as stop:
        report_main([str(root), "--no-figures"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("gendgrl-report: ") and "Traceback" not in err
    if case == "corrupt":
        assert "results.json is not valid JSON" in err and "overwrite=true" in err


def test_a_second_process_cannot_train_in_a_run_folder_in_use(tmp_path):
    """Two trainings in one folder used to both exit 0 with epoch000.ckpt and epoch000-v1.ckpt mixed."""
    import subprocess
    import sys

    from gendgrl.runs import claim_run_folder

    run = tmp_path / "run"
    claim_run_folder(run)
    claim_run_folder(run)  # the same process again (a resume in-process): allowed
    code = (
        "import sys\nfrom gendgrl.runs import ConfigError, claim_run_folder\n"
        f"try:\n    claim_run_folder({str(run)!r})\nexcept ConfigError as e:\n    print(e); sys.exit(2)\n"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert other.returncode == 2, other.stderr
    assert f"another process (pid {os.getpid()}) is training in {run}" in other.stdout
    free = tmp_path / "other"
    done = subprocess.run(
        [sys.executable, "-c", code.replace(str(run), str(free))], capture_output=True, timeout=60
    )
    assert done.returncode == 0  # and the lock dies with its process: a killed run never blocks a resume
    again = subprocess.run(
        [sys.executable, "-c", code.replace(str(run), str(free))], capture_output=True, timeout=60
    )
    assert again.returncode == 0


def test_an_unknown_game_is_a_config_error_listing_the_games(tmp_path):
    with pytest.raises(ConfigError, match="env.game='notagame': must be one of bigfish"):
        train(tiny_config(tmp_path, "env.game=notagame"))
    assert not (tmp_path / "run").exists()


def test_a_run_without_a_logger_trains_with_the_default_callbacks(tmp_path):
    # LearningRateMonitor (a default callback) refuses to run without a logger: it is left out then
    results = train(tiny_config(tmp_path, "logger=none", "trainer.max_epochs=1"))
    assert results["epochs_trained"] >= 1 and (tmp_path / "run" / "results.json").is_file()


def test_a_checkpoint_of_another_algorithm_is_refused_before_training(tmp_path):
    train(tiny_config(tmp_path, "algo=bc", "trainer.max_epochs=1", run="bc"))
    bc_last = tmp_path / "bc" / "checkpoints" / "last.ckpt"
    cfg = tiny_config(tmp_path, "algo=cql", "algo.module.encoder=small", f"ckpt_path={bc_last}", run="cql")
    with pytest.raises(ConfigError, match="holds another model's weights .* than CQL"):
        train(cfg)
    assert not (tmp_path / "cql" / "results.json").exists()


def test_a_signal_in_the_final_evaluation_stops_with_a_message_and_resume_redoes_it(tmp_path, monkeypatch):
    import gendgrl.train as train_module
    from gendgrl.callbacks.preemption import Preempted

    evaluate = train_module.evaluate_splits

    def evaluate_then_sigterm(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # a scheduler's notice, arriving mid-evaluation
        return evaluate(*args, **kwargs)

    monkeypatch.setattr(train_module, "evaluate_splits", evaluate_then_sigterm)
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Preempted, match="SIGTERM during the final evaluation: .* ckpt_path=last") as stopped:
        train(tiny_config(tmp_path, "trainer.max_epochs=1"))
    assert stopped.value.exit_code == 143 and signal.getsignal(signal.SIGTERM) == before
    assert not (tmp_path / "run" / "results.json").exists()
    monkeypatch.setattr(train_module, "evaluate_splits", evaluate)
    results = train(tiny_config(tmp_path, "trainer.max_epochs=1", "ckpt_path=last"))
    assert (tmp_path / "run" / "results.json").is_file() and results["epochs_trained"] >= 1
