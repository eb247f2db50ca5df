"""DQfD (Hester et al., AAAI 2018), sized for CartPole-like tasks, as the RLBNK paper's baseline;
one learner trains a block of S independent seeds together.

Reads top to bottom: the stacked network storage, the learner (acting, ``learn``, the update,
persistence), one seed's greedy policy. The arithmetic of the update and of acting is a backend's
(``DQfDConfig.backend``): ``"numba"`` (the default, :mod:`rlbnk_baselines.dqfd_numba`: one compiled call per
update) or ``"numpy"`` (:mod:`rlbnk_baselines.dqfd_numpy`, the readable reference, no compiler). Both
compute the loss below; their records differ in the last bits (tanh, BLAS), not in what is learned.

Loss, per sampled transition i with importance weight w_i (mean over the batch):
    J = w_i * [ H(Q(s,a) - y_1) + lambda_n * H(Q(s,a) - y_n) + lambda_e * demo_i * J_E ]
        + lambda_l2 * sum ||W||^2
- y_1 = r + disc1 * Q_target(s', argmax_a Q(s', a)): 1-step double-Q target (disc1 = 0 after a
  real terminal, gamma otherwise, so a time-limit truncation bootstraps from its next state).
- y_n = R_n + n_disc * Q_target(s_n, argmax_a Q(s_n, a)): the n-step (n = 10) double-Q target over
  the window that stops at the episode's end (see :mod:`rlbnk_baselines.replay`).
- J_E = max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E), l = margin (0.8) for a != a_E, 0 otherwise, on
  demonstration rows only. H is the Huber loss (delta 1), as in DQN/DQfD.
- L2: an explicit loss term lambda_l2 * (sum of squared entries of the three weight matrices,
  biases excluded), lambda_l2 = 1e-5, not optimiser weight decay.
- The importance weights scale all three per-sample terms (they correct the prioritized draw).
- New priorities are |y_1 - Q(s,a)| (the 1-step TD error, before the update) + eps_a or eps_d.

Pre-training (``pretrain``): ``pretrain_steps`` updates on the demonstrations alone (the agent part
of the replay is still empty), run at the start of the first ``learn`` unless called before; it is
part of the trial's wall time but not of its env steps. Afterwards one update every ``train_freq``
env steps, epsilon-greedy with epsilon = 0.01, the target network copied every ``target_update``
updates (pre-training updates included). beta goes linearly from beta0 (pre-training and the first
episode) to 1 at the last episode of ``learn``.

Seeds. ``DQfD(..., seeds=[s_0, ..., s_{S-1}])`` is S independent runs of that algorithm: seed i has
its own network (``torch.manual_seed(s_i)`` then :func:`rlbnk_baselines.mlp.mlp`, as a single run would
build it), target network, Adam moments and step count, ``np.random.default_rng(s_i)`` (the only
source of its draws, consumed in the same order every time: per env step one row of uniforms for
explore?, the random action and the batch's stratified replay draws, per pre-training update the
latter), prioritized replay (the demonstrations are shared data, their priorities are the seed's),
n-step windows, episode counter and beta. ``learn(venv, episodes)`` steps environment i for seed i
(``venv`` is a :mod:`rlbnk_baselines.vector_env` object); a seed that has run its episodes stops and the
others go on in a smaller stack. Every array has a leading seed axis, and each backend computes a
seed's numbers from its own rows by operations that do not depend on the stack, so a seed gets the
same bits whichever seeds share its block and however many are still running: tests/test_dqfd.py
checks seed 3's records, networks, Adam state and replay alone, in [0, 1, 2, 3] and in [3, 7, 8, 9].
numpy's and SciPy's BLAS are held to one thread (``set_blas_threads``), as torch is.

The replay (demonstrations included) is not part of ``state_dict``, as PPO's rollout is not.

``obs_scale`` (a :class:`rlbnk_baselines.obs_scale.ObsScale`, off by default) rescales every observation
before the Q-network sees it: acting, the replay (agent and demonstration transitions are stored
scaled) and the greedy policies, which take raw observations.
"""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Iterator, Sequence

import numpy as np
import torch

from rlbnk_baselines.configs import DQfDConfig  # noqa: F401 (re-exported: the learner's own config)
# the numpy update's pieces, re-exported: what the tests and benchmarks check against
from rlbnk_baselines.dqfd_numpy import NumpyBackend, double_q_target, margin_loss, stacked_forward  # noqa: F401
from rlbnk_baselines.mlp import mlp, set_torch_threads
from rlbnk_baselines.obs_scale import ObsScale
from rlbnk_baselines.records import EpisodeRecord
from rlbnk_baselines.replay import Batch, NStepBuffer, PrioritizedReplay, demo_transitions
from rlbnk_baselines.vector_env import as_vector


UNIFORM_CHUNK = 64  # rows of uniforms drawn per generator call (one call per seed per chunk)


# ----------------------------------------------------------------- network storage
class Layout:
    """Where the parameters of an :func:`mlp` module sit in a flat float32 vector (``theta[i]`` of a
    stack): layer l as one (out, in + 1) row-major matrix [W_l | b_l], the bias as a last column.

    With a row of ones under every layer's input the bias is then part of the product (no separate
    broadcast add, ~4 us per 192 x 64 activation), and ``dz @ [h; 1]^T`` is the weight and bias
    gradient in one product. ``to_torch``/``from_torch`` convert a vector to and from torch's
    ``parameters_to_vector`` order (W1, b1, W2, b2, W3, b3), the order of ``state_dict``.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: int):
        self.obs_dim, self.n_actions, self.hidden = obs_dim, n_actions, hidden
        self.shapes = [(hidden, obs_dim + 1), (hidden, hidden + 1), (n_actions, hidden + 1)]
        self.slices, offset, torch_order = [], 0, []
        for out, inp in self.shapes:
            self.slices.append(slice(offset, offset + out * inp))
            block = offset + np.arange(out * inp).reshape(out, inp)
            torch_order += [block[:, :-1].reshape(-1), block[:, -1]]  # W (out, in) row-major, then b
            offset += out * inp
        self.size = offset
        self._torch = np.concatenate(torch_order)  # ours[_torch] = torch's vector
        self.weight_mask = np.zeros(self.size, dtype=np.float32)  # weight entries, not biases (for L2)
        for mat in self.views(self.weight_mask[None]):
            mat[..., :-1] = 1.0

    def views(self, stack: np.ndarray) -> list[np.ndarray]:
        """[M1 (S, h, d+1), M2 (S, h, h+1), M3 (S, A, h+1)]: views of an (S, size) stack."""
        return [stack[:, s].reshape((len(stack),) + shape) for s, shape in zip(self.slices, self.shapes)]

    def to_torch(self, row: np.ndarray) -> np.ndarray:
        return np.asarray(row)[self._torch]

    def from_torch(self, vec: np.ndarray) -> np.ndarray:
        out = np.empty(self.size, dtype=np.float32)
        out[self._torch] = vec
        return out

    def row(self, module: torch.nn.Module) -> np.ndarray:
        return self.from_torch(torch.nn.utils.parameters_to_vector(module.parameters()).detach().numpy())

    def module(self, row: np.ndarray) -> torch.nn.Sequential:
        """A fresh :func:`mlp` holding a copy of the parameters ``row``."""
        net = mlp(self.obs_dim, self.n_actions, self.hidden)
        vec = torch.from_numpy(np.array(self.to_torch(row), dtype=np.float32))
        torch.nn.utils.vector_to_parameters(vec, net.parameters())
        return net


class Nets:
    """The network state of some seeds, stacked along the seed axis: parameters and target
    parameters (one (2, S, size) array, so that both nets run on the next states in one stacked
    product), Adam moments and step count, update count. ``take``/``put`` move seeds between a
    block's full stack and the working stack of the seeds still running."""

    ARRAYS = ("params", "adam_m", "adam_v", "adam_t", "updates")

    def __init__(self, layout: Layout, params: np.ndarray, adam_m: np.ndarray, adam_v: np.ndarray,
                 adam_t: np.ndarray, updates: np.ndarray):
        self.layout = layout
        # C order, so that the views below are views (params[:, rows] comes out in another order)
        self.params = np.ascontiguousarray(params)
        self.adam_m, self.adam_v, self.adam_t, self.updates = adam_m, adam_v, adam_t, updates
        self.theta, self.target = self.params  # views: (S, size) each
        self.n = n = len(self.theta)
        self.grad = np.zeros_like(self.theta)
        self.tmp = (np.empty_like(self.theta), np.empty_like(self.theta))  # scratch (gradient, Adam)
        # views made once: the arrays are only ever updated in place
        self.mats = layout.views(self.theta)
        self.target_mats = layout.views(self.target)
        both = layout.views(self.params.reshape(2 * n, -1))
        self.pair_mats = [m.reshape((2, n) + m.shape[1:]) for m in both]  # (2, S, out, in): online, target
        self.grads = layout.views(self.grad)

    def take(self, rows: np.ndarray) -> "Nets":
        return Nets(self.layout, self.params[:, rows], *(getattr(self, k)[rows] for k in self.ARRAYS[1:]))

    def put(self, rows: np.ndarray, other: "Nets") -> None:
        self.params[:, rows] = other.params
        for k in self.ARRAYS[1:]:
            getattr(self, k)[rows] = getattr(other, k)


def set_blas_threads() -> None:
    """One thread for every BLAS loaded so far (numpy's, and SciPy's, which the numba backend's
    products call), as ``set_torch_threads`` does for torch; again when another one has come since.

    OpenBLAS threads the update's 64 x 65 by 65 x 128 products over the cores; with other trials on
    the machine its spinning threads cut throughput by up to 10x.
    """
    from threadpoolctl import threadpool_info, threadpool_limits

    loaded = {lib["filepath"] for lib in threadpool_info() if lib["user_api"] == "blas"}
    if not loaded <= _BLAS_LIMITED:
        _BLAS_LIMITS.append(threadpool_limits(limits=1, user_api="blas"))  # applied now, kept for the process
        _BLAS_LIMITED.update(loaded)


_BLAS_LIMITED: set[str] = set()
_BLAS_LIMITS: list = []


def make_backend(config: DQfDConfig, layout: Layout):
    """The update's arithmetic for ``config.backend`` (see the module docstring)."""
    if config.backend == "numba":
        from rlbnk_baselines.dqfd_numba import NumbaBackend  # compiles (or loads numba's cache) on first use

        return NumbaBackend(config, layout)
    return NumpyBackend(config, layout)


class _Uniforms:
    """Each seed's own stream of uniforms in rows of ``width``, drawn ``UNIFORM_CHUNK`` rows per
    generator call. The seeds asking are always the same or fewer (seeds only stop), all at the
    same row, so seed i's k-th row is the k-th ``width`` draws of its generator in any block."""

    def __init__(self, rngs: list[np.random.Generator], width: int):
        self.rngs, self.width = rngs, width
        self.buf = np.empty((len(rngs), UNIFORM_CHUNK, width))
        self.pos = UNIFORM_CHUNK

    def next(self, sid: np.ndarray) -> np.ndarray:
        if self.pos == UNIFORM_CHUNK:
            for i in range(len(self.rngs))[sid] if isinstance(sid, slice) else sid:
                self.buf[i] = self.rngs[i].random((UNIFORM_CHUNK, self.width))
            self.pos = 0
        self.pos += 1
        return self.buf[sid, self.pos - 1]  # a view when sid is slice(None): read before the next call


# ----------------------------------------------------------------- learner
class DQfD:
    """DQfD learner for a block of seeds; ``learn`` yields (seed index, :class:`EpisodeRecord`) per
    finished episode.

    ``demos``: any object with arrays obs, actions, rewards, next_obs, terminated, truncated
    (consecutive transitions of expert episodes, in order), or None for plain prioritized double DQN
    with n-step returns. ``obs_scale``: an optional fixed input scaling (raw observations in, as everywhere).
    """

    def __init__(self, obs_dim: int, n_actions: int, config: DQfDConfig | None = None,
                 seeds: Sequence[int] = (0,), demos=None, obs_scale: ObsScale | None = None):
        set_torch_threads()
        cfg = self.config = config or DQfDConfig()
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("DQfD needs at least one seed")
        if obs_scale is not None and obs_scale.dim != obs_dim:
            raise ValueError(f"obs_scale has dimension {obs_scale.dim}, the observations {obs_dim}")
        self.obs_dim, self.n_actions, self.obs_scale = obs_dim, n_actions, obs_scale
        n = self.n_seeds = len(self.seeds)
        self.layout = Layout(obs_dim, n_actions, cfg.hidden)
        theta = np.zeros((n, self.layout.size), dtype=np.float32)
        for i, seed in enumerate(self.seeds):
            torch.manual_seed(seed)  # seed i's initial network is the one a single run of it builds
            theta[i] = self.layout.row(mlp(obs_dim, n_actions, cfg.hidden))
        self.nets = Nets(self.layout, np.stack([theta, theta]), np.zeros_like(theta), np.zeros_like(theta),
                         np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64))
        self.rngs = [np.random.default_rng(seed) for seed in self.seeds]
        self.pretrained = np.zeros(n, dtype=bool)
        if demos is not None and np.any(np.asarray(demos.actions) >= n_actions):
            raise ValueError("demonstration actions outside [0, n_actions)")
        if demos is not None and obs_scale is not None:  # the replay holds what the network sees
            demos = SimpleNamespace(obs=obs_scale(demos.obs), next_obs=obs_scale(demos.next_obs),
                                    actions=demos.actions, rewards=demos.rewards, terminated=demos.terminated,
                                    truncated=demos.truncated)
        demo_rows = demo_transitions(demos, cfg.n_step, cfg.gamma) if demos is not None else []
        self.replay = PrioritizedReplay(n, obs_dim, demo_rows, cfg.buffer_size, cfg.alpha, cfg.eps_a, cfg.eps_d,
                                        block=cfg.tree_block)
        self.backend = make_backend(cfg, self.layout)
        set_blas_threads()  # after the backend's import: numba's products run in SciPy's BLAS

    # ----------------------------------------------------------------- acting
    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """The network's float32 inputs for raw observations (any leading shape): ``obs_scale``'d, if set."""
        return np.asarray(obs, dtype=np.float32) if self.obs_scale is None else self.obs_scale(obs)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions, row i of raw obs (S, d) through seed i's network -> (S,)."""
        return self.backend.greedy(self.nets, self.inputs(obs))

    def policy(self, i: int) -> "GreedyPolicy":
        """Seed i's greedy policy (reads the live weights)."""
        if not 0 <= i < self.n_seeds:
            raise IndexError(f"seed index {i} outside [0, {self.n_seeds})")
        return GreedyPolicy(self, i)

    def epsilon(self, env_steps: int) -> float:
        """Exploration rate after ``env_steps`` steps of ``learn``."""
        cfg = self.config
        if cfg.epsilon_decay_steps > 0 and env_steps < cfg.epsilon_decay_steps:
            frac = env_steps / cfg.epsilon_decay_steps
            return cfg.epsilon_start + frac * (cfg.epsilon - cfg.epsilon_start)
        return cfg.epsilon

    def _beta(self, episode: np.ndarray, episodes: int) -> np.ndarray:
        """beta by each seed's own episode index: beta0 at its first episode, 1 at its last."""
        b0 = self.config.beta0
        return b0 + (1.0 - b0) * ((episode - 1) / (episodes - 1) if episodes > 1 else np.ones(len(episode)))

    # ----------------------------------------------------------------- learning loop
    def pretrain(self, steps: int | None = None) -> None:
        """``steps`` (default ``pretrain_steps``) updates on the demonstrations only, before
        interaction, for every seed not pre-trained yet (batched)."""
        steps = self.config.pretrain_steps if steps is None else steps
        sid = np.flatnonzero(~self.pretrained)
        if not len(sid):
            return
        if self.replay.agent_size[sid].any():
            raise RuntimeError("pre-training must come before any interaction")
        if self.replay.n_demo and steps > 0:
            nets = self.nets if len(sid) == self.n_seeds else self.nets.take(sid)
            uniforms = _Uniforms(self.rngs, self.config.batch_size)
            beta = np.full(len(sid), self.config.beta0)
            for _ in range(steps):
                self.backend.train_step(nets, self.replay, sid, uniforms.next(sid), beta)
            if nets is not self.nets:
                self.nets.put(sid, nets)
        self.pretrained[sid] = True

    def learn(self, venv, episodes: int) -> Iterator[tuple[int, EpisodeRecord]]:
        """Pre-train (once), then train every seed for ``episodes`` episodes in ``venv`` (environment i
        for seed i; first reset ``venv.reset(seeds)``; a gymnasium env when there is one seed).
        Yields (seed index, record) as episodes end, seeds in index order within a step."""
        cfg = self.config
        venv = as_vector(venv)
        n, n_act, bsz = self.n_seeds, self.n_actions, cfg.batch_size
        if venv.num_envs != n:
            raise ValueError(f"{venv.num_envs} environments for {n} seeds")
        start = time.perf_counter()
        self.pretrain()
        if episodes < 1:
            return
        replay = self.replay
        acc = NStepBuffer(n, cfg.n_step, cfg.gamma, self.obs_dim)
        uniforms = _Uniforms(self.rngs, 2 + bsz)  # per step: explore?, random action, the replay draw
        episode = np.ones(n, dtype=np.int64)
        env_steps = np.zeros(n, dtype=np.int64)
        length = np.zeros(n, dtype=np.int64)
        ret_true, ret_agent = np.zeros(n), np.zeros(n)
        beta = self._beta(episode, episodes)
        active = np.ones(n, dtype=bool)
        actions = np.zeros(n, dtype=np.int64)
        sid = np.arange(n)  # the running seeds; `nets` holds their rows (the full stack while all run)
        nets = self.nets
        obs = self.inputs(venv.reset(self.seeds))  # from here on obs and next_obs are network inputs
        t = 0  # env steps so far: the same for every running seed (they all started together)
        sel = slice(None)  # `sid` as an index: views instead of copies while every seed runs
        ready = False  # every running seed may update (stays so: its replay only grows)
        while True:
            u = uniforms.next(sel)
            o = obs[sel]
            act = self.backend.greedy(nets, o)
            explore = u[:, 0] < self.epsilon(t)
            if explore.any():
                act = np.where(explore, np.minimum((u[:, 1] * n_act).astype(np.int64), n_act - 1), act)
            actions[sel] = act
            next_obs, reward, terminated, truncated, true = venv.step(actions, active)
            next_obs = self.inputs(next_obs)
            term, trunc = np.asarray(terminated[sel], dtype=bool), np.asarray(truncated[sel], dtype=bool)
            replay.add(*acc.push(sid, o, act, reward[sel], next_obs[sel], term, trunc))
            t += 1
            length[sel] += 1
            env_steps[sel] += 1
            ret_agent[sel] += reward[sel]
            ret_true[sel] += true[sel]
            if t % cfg.train_freq == 0:
                if not ready:
                    train = (replay.agent_added[sid] >= cfg.learning_starts) & (replay.size(sid) > 0)
                    ready = bool(train.all())
                if ready:
                    self.backend.train_step(nets, replay, sid, u[:, 2:], beta[sel])
                elif train.any():  # some seeds wait for learning_starts: update the others alone
                    rows = np.flatnonzero(train)
                    part = nets.take(rows)
                    self.backend.train_step(part, replay, sid[rows], u[rows, 2:], beta[sid[rows]])
                    nets.put(rows, part)
            obs = next_obs
            ended = term | trunc
            if not ended.any():
                continue
            done = np.zeros(n, dtype=bool)
            done[sel] = ended
            if nets is not self.nets:
                self.nets.put(sid, nets)  # whoever reads a yielded record sees the current networks
            wall = time.perf_counter() - start
            for i in np.flatnonzero(done):
                yield int(i), EpisodeRecord(episode=int(episode[i]), env_steps=int(env_steps[i]),
                                            length=int(length[i]), true_return=float(ret_true[i]),
                                            agent_return=float(ret_agent[i]), knowledge_share=0.0,
                                            wall_time=wall)
            episode[done] += 1
            length[done] = 0
            ret_true[done] = ret_agent[done] = 0.0
            beta[done] = self._beta(episode[done], episodes)
            finished = done & (episode > episodes)
            if finished.any():
                active &= ~finished
                sid = sel = np.flatnonzero(active)
                if not len(sid):
                    return
                nets = self.nets.take(sid)  # the still running seeds go on in a smaller stack
            if (done & active).any():
                obs = self.inputs(venv.reset_done(done & active))

    # ----------------------------------------------------------------- update
    def train_step(self, nets: Nets, sid: np.ndarray, u: np.ndarray, beta: np.ndarray) -> dict:
        """One prioritized update of each seed in ``sid`` (rows of ``nets``), from its uniforms
        ``u`` (S', B): sample, gradient, Adam, new priorities, target copy. Returns each seed's
        sampled rows, importance weights and |1-step TD| (S', B)."""
        return self.backend.train_step(nets, self.replay, sid, u, beta, report=True)

    def loss_and_grad(self, nets: Nets, batch: Batch, weights: np.ndarray,
                      with_loss: bool = False) -> tuple[np.ndarray | None, np.ndarray]:
        """The DQfD loss of each seed's batch; writes the gradients into ``nets.grad``; returns
        (per-seed loss if ``with_loss``, |1-step TD| (S', B))."""
        return self.backend.loss_and_grad(nets, batch, weights, with_loss)

    def adam_step(self, nets: Nets) -> None:
        """torch.optim.Adam's update (betas 0.9/0.999) of every seed, in place, each with its own step count."""
        self.backend.adam_step(nets)

    # ----------------------------------------------------------------- persistence
    def state_dict(self) -> list[dict]:
        """One dict per seed: its Q-network (a torch state dict), target, Adam state, counters."""
        out = []
        for i in range(self.n_seeds):
            nets = self.nets
            out.append({
                "q_net": self.layout.module(nets.theta[i]).state_dict(),
                # flat vectors in torch's parameters_to_vector order, as the single-seed version saved them
                "target": self.layout.to_torch(nets.target[i]),
                "adam_m": self.layout.to_torch(nets.adam_m[i]),
                "adam_v": self.layout.to_torch(nets.adam_v[i]),
                "adam_t": int(nets.adam_t[i]),
                "updates": int(nets.updates[i]),
                "pretrained": bool(self.pretrained[i]),
            })
        return out

    def load_state_dict(self, states: Sequence[dict]) -> None:
        if len(states) != self.n_seeds:
            raise ValueError(f"{len(states)} states for {self.n_seeds} seeds")
        for i, state in enumerate(states):
            net = mlp(self.obs_dim, self.n_actions, self.config.hidden)
            net.load_state_dict(state["q_net"])  # checks the shapes
            self.nets.theta[i] = self.layout.row(net)
            self.nets.target[i] = self.layout.from_torch(state["target"])
            self.nets.adam_m[i] = self.layout.from_torch(state["adam_m"])
            self.nets.adam_v[i] = self.layout.from_torch(state["adam_v"])
            self.nets.adam_t[i] = state["adam_t"]
            self.nets.updates[i] = state["updates"]
            self.pretrained[i] = state["pretrained"]


class GreedyPolicy:
    """One seed of a :class:`DQfD` block as a greedy policy: ``act(obs)``, ``act_batch(obs (N, d))`` and
    ``decide_batch``, on the seed's live weights."""

    def __init__(self, agent: DQfD, i: int):
        self.agent, self.i = agent, i

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (N, d) -> (N, A), or (d,) -> (A,)."""
        x = self.agent.inputs(obs)
        q = self.agent.backend.q_values(self.agent.nets.theta[self.i], np.atleast_2d(x))
        return q if x.ndim == 2 else q[0]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.argmax(self.q_values(np.atleast_2d(obs)), axis=1)

    def decide_batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(greedy actions, where a guide decided): the PPO policies' interface; DQfD has no guide."""
        actions = self.act_batch(obs)
        return actions, np.zeros(len(actions), dtype=bool)

    def act(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.q_values(obs)))

    __call__ = act

    def module(self) -> torch.nn.Sequential:
        """The seed's Q-network as a torch :func:`mlp` (a copy)."""
        return self.agent.layout.module(self.agent.nets.theta[self.i])
