"""Past-tense messages the screens and workers post to the app (Textual only).

Workers (connect, record, propose) report back with one message when something has happened,
never one per sample: live values are polled from a timer instead.
"""

from __future__ import annotations

from textual.message import Message


class SessionOpened(Message):
    """The current session changed (opened, created or imported). ``session`` is a
    ``teachtool.session.Session``."""

    def __init__(self, session) -> None:
        self.session = session
        super().__init__()


class RigConnected(Message):
    """The rig finished connecting (in a worker). ``kind`` names it."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        super().__init__()


class RigFailed(Message):
    """Connecting or commanding the rig failed; ``error`` is for the operator."""

    def __init__(self, error: str) -> None:
        self.error = error
        super().__init__()


class RecordingStopped(Message):
    """A recording ended (operator, end of the scripted demo, error or hangup). ``summary`` is the
    recorder's dict (samples, duration_s, dropped_frames, stopped_by, ok, error?)."""

    def __init__(self, summary: dict) -> None:
        self.summary = summary
        super().__init__()


class ReplayFinished(Message):
    """A batch ended (done, stopped or failed); ``summary`` is ``ReplayRunner.summary``."""

    def __init__(self, summary: dict) -> None:
        self.summary = summary
        super().__init__()


class TrainingFinished(Message):
    """The training worker ended (done, cancelled or failed)."""

    def __init__(self, live) -> None:  # a ``train_job.TrainLive``
        self.live = live
        super().__init__()


class ReportBuilt(Message):
    """The Results screen's report worker ended: ``report`` (None on an error, then ``error``)."""

    def __init__(self, report: dict | None, error: str | None = None) -> None:
        self.report = report
        self.error = error
        super().__init__()
