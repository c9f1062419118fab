"""The engine against outputs recorded before issue 12's refactor (``tests/reference/record.py``): paper and
20 random seeds, random actions and the expert, observations, rewards, ends and every numeric info leaf
equal to 1e-9, so models trained before it stay valid."""

import numpy as np
import pytest

import fleet_env
from tests.reference.record import OUT, cases, run_case

_REF = np.load(OUT)


@pytest.mark.parametrize("case", cases(), ids=[c[0] for c in cases()])
def test_matches_recorded_outputs(case):
    from baselines.expert import ExpertPolicy

    name, scenario, overrides, seed, policy, steps = case
    rec = run_case(lambda: fleet_env.parallel_env(scenario, **overrides), lambda e: ExpertPolicy(e, "oracle"), seed, policy, steps)
    for key, got in rec.items():
        want = _REF[f"{name}/{key}"]
        assert got.shape == want.shape, f"{name} {key}: shape {got.shape} != {want.shape}"
        np.testing.assert_allclose(got.astype(float), want.astype(float), rtol=0, atol=1e-9, err_msg=f"{name} {key}")
