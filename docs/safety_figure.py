"""Draw docs/safety.png: the bundled ``safety`` mission (100 agents, min_separation 0.5, two
keep-out zones). Run: python docs/safety_figure.py"""

from pathlib import Path

from matplotlib.figure import Figure

import dfswarm as dfs
from dfswarm.output.plot import plot_cost, plot_trajectories, save_figure

res = dfs.simulate(dfs.load_scenario("safety"))
d = res.scenario.safety.min_separation
fig = Figure(layout="constrained", figsize=(13.0, 6.0))
gs = fig.add_gridspec(2, 2, width_ratios=[1.2, 1.0])
plot_trajectories(res, fig.add_subplot(gs[:, 0]), background="desired")
ax = fig.add_subplot(gs[0, 1])
ax.plot(res.time, res.extra["safety_min_distance"], color="C0", label="smallest pair distance")
ax.axhline(d, color="C3", ls="--", label=f"min_separation = {d:g}")
ax.set_ylabel("distance")
ax.set_title("separation kept at every step")
ax.legend(loc="upper right", fontsize="small")
plot_cost(res, fig.add_subplot(gs[1, 1], sharex=ax), log="auto")
save_figure(fig, Path(__file__).with_name("safety.png"))
