"""TensorBoard: event files in the run directory's ``tensorboard/``, so that ``tensorboard --logdir
EXP/runs`` shows an experiment's runs side by side (by task, variant and seed, as the directories and
the HParams tab name them). TensorBoard keeps no files: the final scores are logged as numbers."""

from __future__ import annotations

from collections.abc import Mapping

from morphgen.store import TENSORBOARD
from morphgen.tracking import RunInfo, Settings

KEY_METRICS = ("f", "best_f", "generalists")
"""The scalars the HParams tab sets beside each run's settings."""


class TensorboardTracker:
    """One morphgen run as the event files of one TensorBoard run; a resumed run purges what it logged
    from its checkpoint's generation on, so a step is never shown twice."""

    holds_files = False

    def __init__(self, settings: Settings, run: RunInfo, start: int):
        from torch.utils.tensorboard import SummaryWriter

        self.tags = dict(run.tags)
        self.writer = SummaryWriter(log_dir=str(run.path / TENSORBOARD), purge_step=start or None)

    def params(self, settings: Mapping[str, str]) -> None:
        from torch.utils.tensorboard.summary import hparams

        values = {**self.tags, **settings}
        for summary in hparams(values, dict.fromkeys(KEY_METRICS, 0.0)):
            self.writer.file_writer.add_summary(summary)
        table = "\n".join(f"| {k} | {v} |" for k, v in values.items())
        self.writer.add_text("settings", f"| setting | value |\n|---|---|\n{table}", 0)

    def log(self, generation: int, metrics: Mapping[str, float]) -> None:
        for key, value in metrics.items():
            self.writer.add_scalar(key, value, generation)
        self.writer.flush()

    def close(self, status: str) -> None:
        self.writer.add_text("status", status)
        self.writer.close()
