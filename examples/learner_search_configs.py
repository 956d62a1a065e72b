#!/usr/bin/env python3
"""Random candidates for examples/learner_search.rs: one ScheduleConfig in RON per line.

    python3 examples/learner_search_configs.py broad|focused SEED COUNT

broad: PI²-CMA with 5, 7, 8 or 11 trials per epoch (72 trials in all), σ 20-90, its
range, γ, c, adaptation, reuse; the VFA's step, random-step probability, μ, smoothing and
decay; the goal epochs; restart from the best test on or off. focused: 7 trials per
epoch and narrower ranges around what the broad search found. Python's `random` with a
seed gives the same candidates on every machine (uniform and choice are stable).
"""
import random
import sys


def broad():
    tr = random.choice([7, 7, 8, 5, 11])
    ep = 72 // (tr + 1)
    sig = random.uniform(20, 90)
    smax = sig * random.uniform(1.0, 3.0)
    smin = sig * random.uniform(0.2, 1.0)
    shape = (f"Pi2Cma((sigma:{sig:.1f},gamma:{random.uniform(0.8, 3):.2f},c:{random.choice([5, 10, 10, 15, 20])}.0,"
             f"trials:{tr},adapt:{random.choice(['true', 'false'])},adapt_rate:{random.uniform(0.2, 1):.2f},"
             f"sigma_min:{smin:.1f},sigma_max:{smax:.1f},reuse:{random.choice([0, 1, 1, 2, 3, 5])}))")
    ge = max(1, min(ep, round(ep * random.uniform(0.4, 1.0))))
    vfa = (f"(step_m:{random.uniform(0.008, 0.03):.4f},random_p:{random.uniform(0.1, 0.6):.2f},"
           f"mu:{random.uniform(0.4, 0.95):.2f},smoothing:{random.uniform(0.8, 2):.2f},"
           f"step_decay:{random.uniform(0.7, 0.98):.2f},step_decay_after:{random.choice([0, 1, 2, 3])})")
    rs = random.choice(["Off", "WeightsAndFinalGoal"])
    return f"(shape:{shape},epochs:{ep},goal_epochs:{ge},vfa:{vfa},restart:{rs})"


def focused():
    tr, ep = 7, 9
    sig = random.uniform(45, 80)
    adapt = random.choice(['true', 'false'])
    smax = sig * random.uniform(1.0, 2.5)
    smin = sig * random.uniform(0.3, 1.0)
    shape = (f"Pi2Cma((sigma:{sig:.1f},gamma:{random.uniform(0.8, 1.8):.2f},c:{random.choice([8, 10, 12, 15, 20])}.0,"
             f"trials:{tr},adapt:{adapt},adapt_rate:{random.uniform(0.2, 0.8):.2f},sigma_min:{smin:.1f},"
             f"sigma_max:{smax:.1f},reuse:{random.choice([0, 1, 2, 3, 4])}))")
    ge = random.choice([4, 5, 6, 7, 8])
    vfa = (f"(step_m:{random.uniform(0.01, 0.028):.4f},random_p:{random.uniform(0.2, 0.6):.2f},"
           f"mu:{random.uniform(0.45, 0.9):.2f},smoothing:{random.uniform(0.9, 2):.2f},"
           f"step_decay:{random.uniform(0.75, 0.98):.2f},step_decay_after:{random.choice([0, 1, 2, 3])})")
    rs = random.choice(["Off", "WeightsAndFinalGoal"])
    return f"(shape:{shape},epochs:{ep},goal_epochs:{ge},vfa:{vfa},restart:{rs})"


if __name__ == "__main__":
    kind, seed, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    random.seed(seed)
    make = {"broad": broad, "focused": focused}[kind]
    for _ in range(count):
        print(make())
