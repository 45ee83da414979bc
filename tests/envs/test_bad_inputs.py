"""Bad inputs are refused with a specific exception and a one-line message naming the problem (table-driven).

Each case: what is passed, the exception type, a substring of the message.
"""

import numpy as np
import pytest

from envs.cvae_reloc import CVAERelocEnv
from envs.vector import CVAERelocVectorEnv
from reloc.checkpoint import CheckpointError


def _pose(position=(0.3, 1.4, -6.0), **row):
    T = np.eye(4)
    T[:3, 3] = position
    for (i, j), v in row.items():
        T[i, j] = v
    return T


def _bottom_row(T):
    T = T.copy()
    T[3] = (0.0, 0.0, 1.0, 1.0)
    return T


def _sheared(T):
    T = T.copy()
    T[0, 1] = 0.5
    return T


def _nan(T):
    T = T.copy()
    T[1, 3] = np.nan
    return T


CONSTRUCTOR_CASES = [
    ({"n_samples": 0}, ValueError, "n_samples must be an integer in [1, 4096], got 0"),
    ({"n_samples": 2.5}, ValueError, "n_samples must be an integer"),
    ({"m_samples": True}, ValueError, "m_samples must be an integer"),
    ({"m_samples": 10**6}, ValueError, "m_samples must be an integer in [1, 4096]"),
    ({"image_size": 0}, ValueError, "image_size must be an integer in [16, 1024], got 0"),
    ({"image_size": -32}, ValueError, "image_size must be an integer in [16, 1024]"),
    ({"image_size": 64.0}, ValueError, "image_size must be an integer"),
    ({"move_step": float("nan")}, ValueError, "move_step must be a finite number in (0, 10], got nan"),
    ({"move_step": 0.0}, ValueError, "move_step must be a finite number in (0, 10]"),
    ({"move_step": "far"}, ValueError, "move_step must be a finite number"),
    ({"turn_step_deg": float("inf")}, ValueError, "turn_step_deg must be a finite number in (0, 180]"),
    ({"pitch_step_deg": 120.0}, ValueError, "pitch_step_deg must be a finite number in (0, 90]"),
    ({"success_t_m": -1.0}, ValueError, "success_t_m must be a finite number in (0, inf]"),
    ({"success_r_deg": 0}, ValueError, "success_r_deg must be a finite number in (0, 180]"),
    ({"confident_uncertainty": float("nan")}, ValueError, "confident_uncertainty must be a number"),
    ({"uncertainty_gain": float("nan")}, ValueError, "uncertainty_gain must be a finite number"),
    ({"step_cost": -0.1}, ValueError, "step_cost must be a finite number in [0, inf]"),
    ({"success_bonus": float("inf")}, ValueError, "success_bonus must be a finite number"),
    ({"uncertainty": "mc_dropout"}, ValueError, "uncertainty must be one of score, cycle, gap, exact"),
    (
        {"reward": "fun"},
        ValueError,
        "reward must be one of ['confident', 'confident_correct', 'error', 'uncertainty'], got 'fun'",
    ),
    ({"include_image": "yes"}, ValueError, "include_image must be True or False, got 'yes'"),
    ({"continuous": 1}, ValueError, "continuous must be True or False, got 1"),
    ({"scene_seed": -1}, ValueError, "scene_seed must be an integer in [0, 2147483647]"),
    ({"scene_params": [1, 2]}, ValueError, "scene_params must be a dict"),
    ({"scene_family": "castle"}, ValueError, "unknown scene family 'castle'; choose from"),
    ({"lighting": "disco"}, ValueError, "unknown lighting preset 'disco'; choose from"),
    ({"scene_params": {"bogus": 1}}, ValueError, "unknown CorridorParams parameter(s) ['bogus']"),
    ({"yfov_deg": 30.0}, ValueError, "yfov_deg=30 differs from the 70 deg the checkpoint"),
    ({"yfov_deg": 0.0}, ValueError, "yfov_deg must be a finite number in (0, 179]"),
    ({"device": "tpu"}, ValueError, "unknown device 'tpu'; use auto, cpu, cuda or cuda:N"),
    ({"device": 0}, ValueError, "device must be 'cpu', 'cuda', 'cuda:N' or 'auto'"),
    ({"torch_threads": 0}, ValueError, "torch_threads must be an integer in [1, 1024]"),
    ({"inference_threads": 0}, ValueError, "inference_threads must be an integer in [1, 256], got 0"),
    ({"inference_threads": 2, "torch_threads": 2}, ValueError, "torch_threads=2 would oversubscribe the cores"),
    ({"inference_processes": 0}, ValueError, "inference_processes must be an integer in [1, 256], got 0"),
    ({"inference_processes": 2, "inference_threads": 2}, ValueError, "both split the batch into chunks: choose one"),
    ({"inference_processes": 2, "torch_threads": 2}, ValueError, "torch_threads=2 would oversubscribe the cores"),
    ({"fuse_backbone": "yes"}, ValueError, "fuse_backbone must be True or False, got 'yes'"),
    ({"start_families": ("yaw", "roll")}, ValueError, "start_families must be a non-empty sequence of distinct names"),
    ({"start_families": "yaw"}, ValueError, "start_families must be a non-empty sequence of distinct names of"),
    ({"render_mode": "ascii"}, ValueError, "render_mode must be one of ['rgb_array', 'human'] or None, got 'ascii'"),
    ({"uncertainty_ema": 0.5}, TypeError, "got unknown arguments ['uncertainty_ema']; allowed:"),
    ({"checkpoint": 3}, ValueError, "checkpoint must be a path or None"),
    ({"checkpoint": "/nonexistent/missing.pt"}, FileNotFoundError, "checkpoint not found: /nonexistent/missing.pt"),
]

DISCRETE_ACTION_CASES = [
    (8, ValueError, "discrete action must be in [0, 8), got 8"),
    (-1, ValueError, "discrete action must be in [0, 8), got -1"),
    (2.5, ValueError, "discrete action must be an integer in [0, 8), got 2.5 (float)"),
    (np.nan, ValueError, "discrete action must be an integer in [0, 8), got nan"),
    ("left", ValueError, "discrete action must be an integer in [0, 8), got 'left' (str)"),
    (None, ValueError, "discrete action must be an integer in [0, 8), got None"),
    (True, ValueError, "discrete action must be an integer in [0, 8), got True (bool)"),
    (1 + 2j, ValueError, "discrete action must be a real integer in [0, 8), got complex"),
    (np.complex64(1), ValueError, "discrete action must be a real integer in [0, 8), got complex"),
    (np.array([1, 2]), ValueError, "discrete action must be an integer in [0, 8)"),
]

CONTINUOUS_ACTION_CASES = [
    (np.array([2.0, 0, 0, 0]), ValueError, "continuous action must lie in [-1, 1]"),
    (np.array([np.nan, 0, 0, 0]), ValueError, "continuous action contains NaN or inf"),
    (np.array([np.inf, 0, 0, 0]), ValueError, "continuous action contains NaN or inf"),
    (np.zeros(3), ValueError, "continuous action must have shape (4,), got (3,)"),
    (np.zeros((1, 4)), ValueError, "continuous action must have shape (4,), got (1, 4)"),
    (np.array([1j, 0, 0, 0]), ValueError, "continuous action must be real, got complex"),
    ("fwd", ValueError, "continuous action must be 4 real numbers in [-1, 1], got 'fwd'"),
    (None, ValueError, "continuous action must be 4 real numbers in [-1, 1], got None"),
    ([0, "a", 0, 0], ValueError, "continuous action must be 4 real numbers in [-1, 1]"),
]

RESET_CASES = [
    ({"light_scale": 0.0}, ValueError, "options['light_scale'] must be a number in (0, 1], got 0.0"),
    ({"light_scale": 1.5}, ValueError, "options['light_scale'] must be a number in (0, 1]"),
    ({"light_scale": True}, ValueError, "options['light_scale'] must be a number in (0, 1]"),
    ({"light_scale": np.nan}, ValueError, "options['light_scale'] must be a number in (0, 1]"),
    ({"teleport": 1}, ValueError, "unknown reset options ['teleport']; allowed: ['start', 'ood_family'"),
    ({"start": "flying"}, ValueError, "options['start'] must be one of ('ood', 'mapped', 'random'), got 'flying'"),
    ({"ood_family": "castle"}, ValueError, "unknown OOD family 'castle'; choose from ['lateral'"),
    ({"ood_family": "yaw", "level": -1.0}, ValueError, "yaw level must be a finite number >= 0"),
    ({"ood_family": "yaw", "level": np.nan}, ValueError, "yaw level must be a finite number >= 0"),
    ({"ood_family": "light", "level": 2.0}, ValueError, "light"),
    ({"level": 0.5}, ValueError, "options['level'] needs options['ood_family']"),
    ({"start": "mapped", "ood_family": "yaw"}, ValueError, "options['ood_family'] needs start 'ood'"),
    ({"world_from_cam": _bottom_row(_pose())}, ValueError, "the bottom row of a pose must be [0, 0, 0, 1]"),
    ({"world_from_cam": _pose()[:3]}, ValueError, "options['world_from_cam'] must have shape (4, 4), got (3, 4)"),
    ({"world_from_cam": _nan(_pose())}, ValueError, "options['world_from_cam'] contains NaN or inf"),
    ({"world_from_cam": _sheared(_pose())}, ValueError, "rotations must be proper rotation matrices"),
    ({"world_from_cam": _pose() + 0j}, ValueError, "options['world_from_cam'] must be real-valued"),
    ({"world_from_cam": "here"}, ValueError, "options['world_from_cam'] must be numeric"),
    ({"world_from_cam": _pose((100.0, 1.4, -6.0))}, ValueError, "outside the free space"),
    ({"world_from_cam": _pose(), "start": "mapped"}, ValueError, "combines only with 'light_scale'"),
    ("mapped", ValueError, "options must be a dict or None, got str"),
]

VECTOR_CASES = [
    ({"num_envs": 0}, ValueError, "num_envs must be a positive integer, got 0"),
    ({"num_envs": 2.0}, ValueError, "num_envs must be a positive integer, got 2.0"),
    ({"num_envs": 2, "max_episode_steps": 0}, ValueError, "max_episode_steps must be a positive integer or None"),
    ({"num_envs": 2, "autoreset_mode": "Later"}, ValueError, "autoreset_mode must be one of ['NextStep'"),
    ({"num_envs": 2, "render_mode": "human"}, ValueError, "render_mode must be one of ['rgb_array'] or None"),
    ({"num_envs": 2, "n_samples": -3}, ValueError, "n_samples must be an integer in [1, 4096]"),
    ({"num_envs": 2, "bogus": 1}, TypeError, "CVAERelocVectorEnv got unknown arguments ['bogus']"),
]


def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert "\n" not in msg, f"message is not one line: {msg!r}"
    return msg


@pytest.mark.parametrize(("kwargs", "exc", "msg"), CONSTRUCTOR_CASES, ids=lambda v: repr(v)[:40])
def test_bad_constructor_argument(tiny_kwargs, kwargs, exc, msg):
    with pytest.raises(exc) as e:
        CVAERelocEnv(**{**tiny_kwargs, **kwargs})
    assert msg in _one_line(e.value)


def test_a_corrupt_checkpoint_names_the_file(tmp_path):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError) as e:
        CVAERelocEnv(checkpoint=bad)
    assert "corrupt.pt is not a readable cvae-reloc checkpoint" in _one_line(e.value)


@pytest.fixture(scope="module")
def discrete_env(tiny_checkpoint):
    env = CVAERelocEnv(checkpoint=tiny_checkpoint, n_samples=4, m_samples=4)
    env.reset(seed=0)
    yield env
    env.close()


@pytest.fixture(scope="module")
def continuous_env(tiny_checkpoint):
    env = CVAERelocEnv(checkpoint=tiny_checkpoint, n_samples=4, m_samples=4, continuous=True)
    env.reset(seed=0)
    yield env
    env.close()


@pytest.mark.parametrize(("action", "exc", "msg"), DISCRETE_ACTION_CASES, ids=lambda v: repr(v)[:30])
def test_bad_discrete_action(discrete_env, action, exc, msg):
    with pytest.raises(exc) as e:
        discrete_env.step(action)
    assert msg in _one_line(e.value)


@pytest.mark.parametrize(("action", "exc", "msg"), CONTINUOUS_ACTION_CASES, ids=lambda v: repr(v)[:30])
def test_bad_continuous_action(continuous_env, action, exc, msg):
    with pytest.raises(exc) as e:
        continuous_env.step(action)
    assert msg in _one_line(e.value)


@pytest.mark.parametrize(("options", "exc", "msg"), RESET_CASES, ids=lambda v: repr(v)[:40])
def test_bad_reset_options(discrete_env, options, exc, msg):
    with pytest.raises(exc) as e:
        discrete_env.reset(seed=0, options=options)
    assert msg in _one_line(e.value)
    discrete_env.reset(seed=0)  # a good reset afterwards works


def test_step_before_reset_after_a_failed_reset_and_after_close(tiny_kwargs):
    env = CVAERelocEnv(**tiny_kwargs)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(0)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before render\(\)"):
        CVAERelocEnv(render_mode="rgb_array", **tiny_kwargs).render()
    env.reset(seed=0)
    env.step(0)
    with pytest.raises(ValueError):
        env.reset(options={"start": "nowhere"})
    with pytest.raises(RuntimeError, match=r"the last reset\(\) failed \(see its error\); call reset\(\) again"):
        env.step(0)
    env.reset(seed=1)
    env.step(0)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(0)
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()


@pytest.mark.parametrize(("kwargs", "exc", "msg"), VECTOR_CASES, ids=lambda v: repr(v)[:40])
def test_bad_vector_env_argument(tiny_kwargs, kwargs, exc, msg):
    with pytest.raises(exc) as e:
        CVAERelocVectorEnv(**{**tiny_kwargs, **kwargs})
    assert msg in _one_line(e.value)


VECTOR_CALL_CASES = [
    ("step", np.array([0, 1, 2]), ValueError, "actions must have shape (2,), got (3,)"),
    ("step", np.array([0, 9]), ValueError, "discrete action of env 1 must be in [0, 8), got 9"),
    ("step", np.array([0.5, 1.0]), ValueError, "discrete action of env 0 must be an integer"),
    ("step", None, ValueError, "actions must be an array of 2 actions, got None"),
    ("reset", {"seed": [1, 2, 3]}, ValueError, "seed must be None, an int or a list of 2 seeds, got 3 seeds"),
    ("reset", {"options": {"reset_mask": np.array([1, 0])}}, ValueError, "options['reset_mask'] must be a bool array"),
    ("reset", {"options": {"reset_mask": np.zeros(2, bool)}}, ValueError, "options['reset_mask'] must be a bool array"),
    ("reset", {"options": {"start": "flying"}}, ValueError, "options['start'] must be one of"),
]


@pytest.fixture(scope="module")
def vector_env(tiny_checkpoint):
    env = CVAERelocVectorEnv(2, checkpoint=tiny_checkpoint, n_samples=4, m_samples=4)
    yield env
    env.close()


@pytest.mark.parametrize(("method", "arg", "exc", "msg"), VECTOR_CALL_CASES, ids=lambda v: repr(v)[:40])
def test_bad_vector_env_call(vector_env, method, arg, exc, msg):
    vector_env.reset(seed=0)
    with pytest.raises(exc) as e:
        if method == "step":
            vector_env.step(arg)
        else:
            vector_env.reset(**arg)
    assert msg in _one_line(e.value)


def test_vector_step_before_reset_is_refused(tiny_kwargs):
    env = CVAERelocVectorEnv(2, **tiny_kwargs)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\) \(envs \[0, 1\] not reset\)"):
        env.step(np.array([0, 0]))
    env.close()


def test_a_vector_env_refused_in_init_closes_quietly():
    """__del__ closes a half-built env: its close must not raise (it did, AttributeError on _core)."""
    env = CVAERelocVectorEnv.__new__(CVAERelocVectorEnv)
    env.close()
    assert env.closed
