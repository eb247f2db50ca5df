"""The learners' hyperparameters: one dataclass each, with its ranges.

Kept apart from the learners so that reading a suite, checking its ``params`` and planning a run
import neither torch nor the learners (seconds per process); each learner's module re-exports its
own (``from rlbnk_baselines.ppo import PPOConfig``). The values a suite runs with are in
``suites/config/hyperparams/``.
"""

from __future__ import annotations

from dataclasses import dataclass

TIMEOUT_MODES = ("bootstrap", "terminal")  # PPO at a time limit: bootstrap V(s') or treat it as terminal
DQFD_BACKENDS = ("numba", "numpy")  # DQfD's update: compiled (rlbnk_baselines/dqfd_numba.py) or the numpy reference
# a stored knowledge step's old log-probability (store_knowledge_steps): log Q, or Q itself as the authors' script
KNOWLEDGE_LOGPROBS = ("log", "raw")


@dataclass
class PPOConfig:
    lr: float = 0.002
    beta1: float = 0.9
    beta2: float = 0.999
    gamma: float = 0.99
    k_epochs: int = 4
    eps_clip: float = 0.2
    update_timestep: int = 2000
    hidden: int = 64
    value_coef: float = 0.5
    entropy_coef: float = 0.01
    timeout: str = "bootstrap"
    store_knowledge_steps: bool = False
    knowledge_logprob: str = "log"  # "raw": the network's probability Q in the log-prob slot (ratio pi / e^Q)
    adam_eps: float = 1e-8  # torch.optim.Adam's default, which PPO-PyTorch keeps

    def __post_init__(self) -> None:
        if self.timeout not in TIMEOUT_MODES:
            raise ValueError(f"timeout must be one of {TIMEOUT_MODES}, got {self.timeout!r}")
        if self.knowledge_logprob not in KNOWLEDGE_LOGPROBS:
            raise ValueError(f"knowledge_logprob must be one of {KNOWLEDGE_LOGPROBS}, got {self.knowledge_logprob!r}")
        checks = {"lr": self.lr > 0, "gamma": 0 < self.gamma <= 1, "eps_clip": 0 < self.eps_clip < 1,
                  "k_epochs": self.k_epochs >= 1, "update_timestep": self.update_timestep >= 1,
                  "hidden": self.hidden >= 1, "beta1": 0 <= self.beta1 < 1, "beta2": 0 <= self.beta2 < 1}
        bad = [name for name, ok in checks.items() if not ok]  # NaN fails every comparison too
        if bad:
            raise ValueError(f"{bad[0]} = {getattr(self, bad[0])!r} is out of range")


@dataclass
class DQfDConfig:
    # --- the DQfD paper's values
    n_step: int = 10  # Hester et al.: n = 10
    lambda_n: float = 1.0  # weight of the n-step TD loss (paper)
    lambda_e: float = 1.0  # weight of the large-margin loss (paper)
    lambda_l2: float = 1e-5  # L2 on the weight matrices, explicit loss term (paper)
    margin: float = 0.8  # l(a_E, a) for a != a_E (paper)
    alpha: float = 0.4  # prioritization exponent (paper)
    beta0: float = 0.6  # initial importance-sampling exponent, annealed linearly to 1 (paper)
    eps_a: float = 0.001  # priority bonus of agent transitions (paper)
    eps_d: float = 1.0  # priority bonus of demonstration transitions (paper)
    epsilon: float = 0.01  # exploration after pre-training (paper)
    # --- choices the paper leaves open at CartPole scale
    gamma: float = 0.99  # the paper's discount; CartPole-v1 episodes last up to 500 steps
    hidden: int = 64  # RLBNK: every network is 2x64 (Tanh)
    lr: float = 1e-3  # Adam step for a 2x64 MLP on CartPole (the paper's 6.25e-5 is for Atari convnets)
    adam_eps: float = 1e-8  # torch's default (the Atari 0.01/32 goes with the Atari lr)
    batch_size: int = 64  # a common size for low-dimensional tasks; Atari used 32
    buffer_size: int = 50_000  # agent part only (demos are extra): ~100+ CartPole episodes of agent data
    pretrain_steps: int = 2_000  # ~64 passes over 2000 demo pairs at batch 64: the greedy net imitates well by then
    target_update: int = 500  # updates between target copies: ~1-2 CartPole episodes late in training
    train_freq: int = 1  # env steps per gradient update (DQfD: one update per step)
    learning_starts: int = 0  # demos fill the replay, so updates can go on from the first step
    huber_delta: float = 1.0  # DQN's Huber loss on both TD terms
    max_grad_norm: float = 0.0  # global gradient-norm clip; 0 = off (DQfD does not clip, Huber bounds the TD gradient)
    epsilon_start: float = 0.01  # optional linear decay from epsilon_start to epsilon ...
    epsilon_decay_steps: int = 0  # ... over this many env steps; 0 = off: pre-training already gives a good greedy policy
    tree_block: int = 32  # leaves per block of the two-level sum structure (fastest measured for ~50k rows)
    backend: str = "numba"  # the update's arithmetic: "numba" (compiled) or "numpy" (the reference, no compiler)

    def __post_init__(self) -> None:
        if self.backend not in DQFD_BACKENDS:
            raise ValueError(f"backend must be one of {DQFD_BACKENDS}, got {self.backend!r}")
        if self.n_step < 1 or self.batch_size < 1 or self.train_freq < 1 or self.target_update < 1:
            raise ValueError("n_step, batch_size, train_freq and target_update must be >= 1")
        if not (self.eps_a > 0 and self.eps_d > 0):
            raise ValueError("eps_a and eps_d must be positive (a zero priority is never replayed)")


@dataclass
class BCConfig:
    hidden: int = 64  # RLBNK: every network is 2x64 (Tanh)
    lr: float = 3e-3  # converges in ~100-150 epochs on 1600 CartPole pairs (1e-3 still improved at 300)
    batch_size: int = 64  # ~25 steps per epoch on 1600 training pairs
    max_epochs: int = 300  # an upper bound; early stopping ends training well before on CartPole
    patience: int = 20  # epochs without a better held-out loss before stopping
    min_delta: float = 1e-4  # an improvement smaller than this does not reset the patience
    val_fraction: float = 0.2  # held-out share of the shuffled pairs (0: no split, train max_epochs)
    weight_decay: float = 0.0  # Adam's L2 (none: early stopping is the regulariser)

    def __post_init__(self) -> None:
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.batch_size < 1 or self.max_epochs < 1 or self.patience < 1:
            raise ValueError("batch_size, max_epochs and patience must be >= 1")
