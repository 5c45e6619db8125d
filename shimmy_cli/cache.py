"""The joblib cache of computed results, keyed by (stage, input_hash) (see `provenance`)."""

from __future__ import annotations

import logging
import pickle
import sys
from collections.abc import Callable
from contextlib import contextmanager

from . import store


def _cached():
    return store.memory(True).cache(_keyed_value, ignore=["compute"])


def in_cache(stage: str, key: str) -> bool:
    """Whether the cache holds a value for (stage, key) (`cached_compute`)."""
    return bool(_cached().check_call_in_cache(stage, key, None))


def cached_compute(stage: str, key: str, compute: Callable, use_cache: bool = True):
    """(value, from_cache) of compute(), cached on (stage, key). A cached value carries the
    key it was computed for and is recomputed if that does not match."""
    if not use_cache:
        return compute(), False
    func = _cached()
    hit = bool(func.check_call_in_cache(stage, key, compute))
    with _joblib_load_failures() as failures:
        try:
            stored = func(stage, key, compute)
        except (EOFError, pickle.UnpicklingError, ValueError, OSError):  # unreadable beyond joblib's own recovery
            failures.append(True)
            stored = (stage, key, compute())
    if failures:  # joblib recomputed it; its traceback was swallowed
        sys.stderr.write(f"note: the cached {stage} result was unreadable: recomputed\n")
        hit = False
    stored_stage, stored_key, value = stored if isinstance(stored, tuple) and len(stored) == 3 else (None, None, None)
    if (stored_stage, stored_key) != (stage, key) or value is None:  # an entry that is not what it claims to be
        sys.stderr.write(f"note: the cached {stage} result does not belong to this computation: recomputed\n")
        value, hit = compute(), False
    return value, hit


@contextmanager
def _joblib_load_failures():
    """Collect (and silence) joblib's 'Exception while loading results' reports, which it logs
    with a traceback before recomputing."""
    failures = []

    class Catch(logging.Filter):
        def filter(self, record):
            if "Exception while loading results" in str(record.getMessage()):
                failures.append(True)
                return False
            return True

    logger = logging.getLogger("joblib")  # joblib's Logger.warn logs there
    catch = Catch()
    logger.addFilter(catch)
    try:
        yield failures
    finally:
        logger.removeFilter(catch)


def _keyed_value(stage: str, key: str, compute: Callable):
    return stage, key, compute()
