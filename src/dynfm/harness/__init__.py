"""The benchmark harness: protocols, the runner, metrics and submissions (docs/design.md, "Results")."""

from dynfm.harness.metrics import score
from dynfm.harness.model_spec import resolve_model
from dynfm.harness.protocol import Protocol
from dynfm.harness.protocol_files import load_protocol
from dynfm.harness.results_file import ResultsFile, load_results
from dynfm.harness.runner import run_benchmark
from dynfm.harness.submission import Submission, load_submission

__all__ = [
    "Protocol",
    "ResultsFile",
    "Submission",
    "load_protocol",
    "load_results",
    "load_submission",
    "resolve_model",
    "run_benchmark",
    "score",
]
