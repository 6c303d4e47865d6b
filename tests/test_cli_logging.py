"""Lightning's messages reach the run's log once, without its advertising tips."""

import logging

from intphys.shared.runtime import tidy_library_logging


def test_lightning_logs_once_through_the_root_handlers_without_tips():
    records = []

    class Collect(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    root = logging.getLogger()
    handler = Collect()
    root.addHandler(handler)
    old_level = root.level
    root.setLevel(logging.INFO)
    try:
        tidy_library_logging()
        tidy_library_logging()                               # a multirun job calls it again
        lightning_logger = logging.getLogger("lightning.pytorch")
        assert lightning_logger.handlers == [] and lightning_logger.propagate
        assert sum(type(f).__name__ == "_DropAdverts" for f in handler.filters) == 1
        child = logging.getLogger("lightning.pytorch.utilities.rank_zero")
        child.info("GPU available: False")
        child.info("💡 Tip: try a cloud logger")
        logging.getLogger("intphys").info("Tip: ours are kept")
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
    assert records == ["GPU available: False", "Tip: ours are kept"]
