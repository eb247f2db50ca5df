"""How a learning curve is scored: the windows every metric, table, progress line and claim uses.

The paper reports learning curves; its text speaks of jump-starts, final performance and of being
near-optimal "within 200 episodes". These numbers fix those words once for the whole suite.

Training returns mix exploration with learning, so every learning trial is also evaluated greedily
on a fixed schedule: EVAL_EPISODES greedy episodes after every EVAL_EVERY-th training episode and
after the last one (:func:`checkpoints`).
"""

JUMP_START_EPISODES = 20  # jump-start = mean return of the first 20 episodes
FINAL_EPISODES = 50  # final performance = mean return of the last 50 episodes
SOLVED_WINDOW = 20  # solved = the trailing 20-episode mean reaches the task's solved return
SOLVED_WITHIN = 200  # "near-optimal within 200 episodes" (section 5.2.1)
EVAL_EVERY = 50  # training episodes between two greedy evaluations of a learner
EVAL_EPISODES = 10  # greedy episodes per evaluation checkpoint


def checkpoints(episodes: int) -> list[int]:
    """The training episodes a learner is evaluated after: EVAL_EVERY, 2 x EVAL_EVERY, ... and always
    the last (a budget need not be a multiple of EVAL_EVERY): 120 -> [50, 100, 120]."""
    return sorted(set(range(EVAL_EVERY, episodes + 1, EVAL_EVERY)) | {episodes})
