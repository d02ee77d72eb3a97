"""The native driver's binding, for the benchmark scripts (it lives in the package,
``sctm_cosim.native``, since the policy's training runs on it)."""

from sctm_cosim.native import NativeEvaluator, SCTMPolicy, SCTMSettings, library_path

__all__ = ["NativeEvaluator", "SCTMPolicy", "SCTMSettings", "library_path"]
