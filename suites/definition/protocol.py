"""How a learning curve is scored: the windows every metric, table, progress line and claim uses.

The paper reports learning curves; its text speaks of jump-starts, final performance and of being
near-optimal "within 200 episodes". These numbers fix those words once for the whole suite.
"""

JUMP_START_EPISODES = 20  # jump-start = mean return of the first 20 episodes
FINAL_EPISODES = 50  # final performance = mean return of the last 50 episodes
SOLVED_WINDOW = 20  # solved = the trailing 20-episode mean reaches the task's solved return
SOLVED_WITHIN = 200  # "near-optimal within 200 episodes" (section 5.2.1)
