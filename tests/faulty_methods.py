"""Methods that misbehave on purpose (imported by path: ``faulty_methods:Faulty``)."""

import time

import numpy as np

from h2g_bench.plan import GripperPlan, umi_plan
from h2g_bench.registry import BaseMethod


class Faulty(BaseMethod):
    needs_episode = True

    def plan(self, episode, *, rng):
        i = int(episode.id.split("-")[-1]) + int(episode.id.split("-")[1])
        kind = i % 4
        if kind == 0:
            raise RuntimeError("boom")
        if kind == 1:
            p = umi_plan(episode)
            p.poses[3, 0, 3] = np.nan
            return p
        if kind == 2:
            time.sleep(30)
        return GripperPlan(poses=np.zeros((0, 4, 4)), timestamps=np.zeros(0))


class Replay(BaseMethod):
    needs_episode = True

    def plan(self, episode, *, rng):
        return umi_plan(episode)
