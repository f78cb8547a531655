"""Monte Carlo campaigns: specs, tasks, engines (local processes, Dask), results, summaries.

Orchestration lives here, not in mission_planner (which stays pure): a task is one
in-process `mission_planner.simulate.simulate` run. docs/experiments.md is the guide.
"""
