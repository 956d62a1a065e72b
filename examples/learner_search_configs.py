#!/usr/bin/env python3
"""Random candidates for examples/learner_search.rs: one ScheduleConfig in RON per line.

    python3 examples/learner_search_configs.py broad|focused|mirrored|five|goalcma|gp|gplocal|gpjoint|gpshape SEED COUNT

broad: PI²-CMA with 5, 7, 8 or 11 trials per epoch (72 trials in all), σ 20-90, its
range, γ, c, adaptation, reuse; the VFA's step, random-step probability, μ, smoothing and
decay; the goal epochs; restart from the best test on or off. focused: 7 trials per
epoch and narrower ranges around what the broad search found. mirrored: PI²-CMA with
mirrored sampling — five by hand around the broad/focused pick (7 trials unmirrored and
mirrored, 6, 8, and 4 with 3 reused; 72 trials or fewer in all), then COUNT random ones
with 4, 6, 7 or 8 trials per epoch (`mirrored 5 150` made the README's). five: mirrored,
5 trials per epoch and 12 epochs, ranges around the mirrored pick (`five 6 240`, the
alternative the README describes and does not keep). Python's `random` with a seed gives
the same candidates on every machine (uniform and choice are stable).

gp: the efficient learner with the goal by the GP model (a first setting by hand, then
COUNT random settings of ℓ, ρ, η, β, its decay, the trust radius and
the goal epochs; two columns as goalcma's; `gp 8 150` made the README's); gplocal: COUNT
random settings near the best of those on the robot (`gplocal 9 60`); gpjoint: COUNT
more near the one chosen (`gpjoint 10 90`); gpshape: the goal by GP with the shape's
settings varied too (explorations per epoch 3, 5, 7 or 4, 6 mirrored, the epochs filling
72 trials, σ 30-70 and its range, γ, c, rate, reuse, sequential selection, and the GP's):
compare's row and, by hand, 7 explorations with 3 goal epochs, then COUNT random ones
(`gpshape 11 150`).

goalcma: the efficient learner with the goal by CMA (the compare row as it is, then COUNT
random settings of its σ, range, h, γ, covariance rate, floor, reuse and goal epochs);
each line is the RON for learner_search, a tab, and the same setting for robot_search
(`cut -f1` / `cut -f2`; `goalcma 3 150` made the README's).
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


def mirrored_cfg(sig, g, c, tr, ad, ar, smin, smax, re, mir, ge, ep, step, rp, mu, sm, sd):
    return (f"(shape:Pi2Cma((sigma:{sig:.1f},gamma:{g:.2f},c:{c}.0,trials:{tr},adapt:{ad},adapt_rate:{ar:.2f},"
            f"sigma_min:{smin:.1f},sigma_max:{smax:.1f},reuse:{re},mirrored:{mir})),"
            f"epochs:{ep},goal_epochs:{ge},vfa:(step_m:{step:.4f},random_p:{rp:.2f},mu:{mu:.2f},smoothing:{sm:.2f},"
            f"step_decay:{sd:.3f}),restart:WeightsAndFinalGoal)")


def mirrored_by_hand():
    pick = (52, 1.2, 10)
    rest = ('true', 0.6, 40, 53)
    vfa = (0.011, 0.27, 0.68, 1.0, 0.94)
    return [
        mirrored_cfg(*pick, 7, *rest, 1, 'false', 7, 9, *vfa),
        mirrored_cfg(*pick, 7, *rest, 1, 'true', 7, 9, *vfa),
        mirrored_cfg(*pick, 6, *rest, 1, 'true', 7, 10, *vfa),
        mirrored_cfg(*pick, 8, *rest, 1, 'true', 6, 8, *vfa),
        mirrored_cfg(52, 1.2, 10, 4, *rest, 3, 'true', 11, 14, 0.011, 0.27, 0.68, 1.0, 0.96),
    ]


def mirrored():
    tr = random.choice([4, 6, 6, 8, 7])
    ep = 72 // (tr + 1)
    sig = random.uniform(35, 80)
    return mirrored_cfg(sig, random.uniform(0.8, 2.0), random.choice([5, 10, 10, 15, 20]), tr,
                        random.choice(['true', 'false']), random.uniform(0.2, 0.9), sig * random.uniform(0.4, 1),
                        sig * random.uniform(1, 2), random.choice([0, 1, 2, 3, 4]), 'true',
                        max(1, round(ep * random.uniform(0.5, 1))), ep, random.uniform(0.008, 0.02),
                        random.uniform(0.15, 0.5), random.uniform(0.5, 0.9), random.uniform(0.8, 1.6),
                        random.uniform(0.85, 0.99) ** ((tr + 1) / 8))


def five():
    sig = random.uniform(45, 60)
    return mirrored_cfg(sig, random.uniform(1.0, 1.4), random.choice([8, 10, 12]), 5, 'true',
                        random.uniform(0.4, 0.8), sig * random.uniform(0.7, 0.85), sig * random.uniform(1.0, 1.2),
                        random.choice([1, 1, 2]), 'true', random.choice([7, 8, 9, 10]), 12, random.uniform(0.009, 0.014),
                        random.uniform(0.2, 0.35), random.uniform(0.6, 0.75), random.uniform(0.9, 1.2),
                        random.uniform(0.93, 0.975))


def goalcma_cfg(s, mx, mn, h, g, rate, fl, re, ge):
    """The efficient learner with the goal by CMA: its RON for learner_search (the combined
    task), a tab, and the same as key=value pairs for robot_search (the robot). The shape
    and schedule are written out as experiments::learning::efficient sets them (with the
    goal by CMA the schedule builds no VFA, so its settings do not matter)."""
    pick = ("(shape:Pi2Cma((sigma:52.0,gamma:1.2,c:10.0,trials:6,adapt:true,adapt_rate:0.6,sigma_min:40.0,"
            "sigma_max:53.0,reuse:1,mirrored:true)),epochs:10,restart:WeightsAndFinalGoal,sequential_ratio:0.4,")
    ron = (pick + f"goal_epochs:{ge},goal_learning:Cma((sigma:{s},trials:6,h:{float(h)},gamma:{g},covariance:Full,"
           f"covariance_rate:{rate},sigma_min:{mn},sigma_max:{mx},relative_floor:{fl},reuse:{re},"
           f"exploration:Weights)))")
    kv = (f"goal_cma={s},gc_h={h},gc_gamma={g},gc_rate={rate},gc_min={mn},gc_max={mx},gc_floor={fl},"
          f"gc_reuse={re},goal_epochs={ge}")
    return ron + "\t" + kv


def goalcma():
    s = random.choice([0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.04])
    mx = max(s, random.choice([0.02, 0.03, 0.05, 0.08]))
    mn = random.choice([0.001, 0.002, 0.004])
    return goalcma_cfg(s, mx, mn, random.choice([5, 10, 20, 40, 80]), random.choice([0.6, 0.8, 1.0, 1.0, 1.2]),
                       random.choice([0.3, 0.5, 0.8, 1.0]), random.choice([0.0, 0.05, 0.2]),
                       random.choice([0, 0, 1, 2, 3]), random.choice([4, 5, 6, 7, 8, 10]))


def gp_cfg(ls, rho, noise, beta, bd, radius, ge):
    """The efficient learner with the goal by the GP model: RON for learner_search, a tab,
    and the same for robot_search (the shape and schedule as experiments::learning::efficient
    sets them; with the GP the schedule builds no VFA)."""
    pick = ("(shape:Pi2Cma((sigma:52.0,gamma:1.2,c:10.0,trials:6,adapt:true,adapt_rate:0.6,sigma_min:40.0,"
            "sigma_max:53.0,reuse:1,mirrored:true)),epochs:10,restart:WeightsAndFinalGoal,sequential_ratio:0.4,")
    ron = (pick + f"goal_epochs:{ge},goal_learning:Gp((length_m:{ls},forget:{rho},noise:{noise},beta:{beta},"
           f"beta_decay:{bd},radius_m:{radius},grid_m:0.002)))")
    kv = (f"gp=1,gp_ls={ls},gp_rho={rho},gp_noise={noise},gp_beta={beta},gp_bdecay={bd},gp_radius={radius},"
          f"goal_epochs={ge}")
    return ron + "\t" + kv


def gp():
    return gp_cfg(random.choice([0.008, 0.01, 0.015, 0.02, 0.03]), random.choice([0.5, 0.7, 0.8, 0.9, 1.0]),
                  random.choice([0.05, 0.1, 0.3, 0.6, 1.0]), random.choice([0.0, 0.5, 1.0, 2.0, 3.0]),
                  random.choice([0.5, 0.7, 0.85, 1.0]), random.choice([0.01, 0.015, 0.02, 0.03, 0.04]),
                  random.choice([4, 5, 6, 7, 8, 10]))


def gplocal():
    return gp_cfg(random.choice([0.007, 0.008, 0.01, 0.012]), random.choice([0.9, 0.95, 1.0, 1.0]),
                  random.choice([0.05, 0.1, 0.1, 0.2, 0.4]), random.choice([0.0, 0.5, 1.0, 1.0, 1.5]),
                  random.choice([0.3, 0.5, 0.5, 0.7]), random.choice([0.025, 0.03, 0.03, 0.04]),
                  random.choice([3, 4, 4, 5, 6]))


def gpjoint():
    return gp_cfg(random.choice([0.008, 0.01, 0.012]), random.choice([0.8, 0.9, 1.0]),
                  random.choice([0.05, 0.1, 0.2, 0.4]), random.choice([0.5, 1.0, 1.5]),
                  random.choice([0.3, 0.5, 0.7]), random.choice([0.025, 0.03, 0.04]),
                  random.choice([3, 4, 5]))


def gpshape_cfg(sig, smin, smax, g, c, tr, mir, rate, re, ratio, ls, rho, noise, beta, bd, radius, ge):
    """The goal by the GP model with the shape's settings varied too: RON for learner_search,
    a tab, and the same for robot_search. The epochs are the most whose trials fit in the
    papers' 72."""
    ep = 72 // (tr + 1)
    ron = (f"(shape:Pi2Cma((sigma:{sig},gamma:{g},c:{float(c)},trials:{tr},adapt:true,adapt_rate:{rate},"
           f"sigma_min:{smin},sigma_max:{smax},reuse:{re},mirrored:{mir})),epochs:{ep},restart:WeightsAndFinalGoal,"
           f"sequential_ratio:{ratio},goal_epochs:{ge},goal_learning:Gp((length_m:{ls},forget:{rho},noise:{noise},"
           f"beta:{beta},beta_decay:{bd},radius_m:{radius},grid_m:0.002)))")
    kv = (f"trials={tr},mirrored={1 if mir == 'true' else 0},epochs={ep},sigma={sig},smin={smin},smax={smax},"
          f"gamma={g},c={c},rate={rate},reuse={re},ratio={ratio},gp=1,gp_ls={ls},gp_rho={rho},gp_noise={noise},"
          f"gp_beta={beta},gp_bdecay={bd},gp_radius={radius},goal_epochs={ge}")
    return ron + "\t" + kv


def gpshape():
    tr, mir = random.choice([(3, 'false'), (5, 'false'), (7, 'false'), (7, 'false'), (4, 'true'), (6, 'true')])
    sig = round(random.uniform(30.0, 70.0), 1)
    ge = max(2, min(72 // (tr + 1), round(random.uniform(20.0, 36.0) / (tr + 1))))
    return gpshape_cfg(sig, round(sig * random.uniform(0.6, 1.0), 1), round(sig * random.uniform(1.0, 1.3), 1),
                       round(random.uniform(0.8, 1.6), 2), random.choice([5, 10, 15]), tr, mir,
                       round(random.uniform(0.4, 1.0), 2), random.choice([0, 1, 2]), random.choice([0.0, 0.2, 0.4]),
                       random.choice([0.008, 0.01, 0.012, 0.015]), random.choice([0.9, 1.0]),
                       random.choice([0.05, 0.1, 0.2, 0.4]), random.choice([0.5, 1.0, 1.5]),
                       random.choice([0.3, 0.5, 0.7]), random.choice([0.025, 0.03, 0.04]), ge)


if __name__ == "__main__":
    kind, seed, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    random.seed(seed)
    make = {"broad": broad, "focused": focused, "mirrored": mirrored, "five": five, "goalcma": goalcma, "gp": gp, "gplocal": gplocal, "gpjoint": gpjoint, "gpshape": gpshape}[kind]
    if kind == "mirrored":
        for line in mirrored_by_hand():
            print(line)
    if kind == "goalcma":
        # compare's "pi2-cma, goal by cma" row as it is
        print(goalcma_cfg(0.02, 0.05, 0.002, 40, 1.0, 1.0, 0.05, 0, 7))
    if kind == "gp":
        # a first setting by hand (ℓ 1.5 cm, ρ 0.8, η 0.3, β 1 decaying by 0.7, 2 cm, and the
        # VFA pick's 7 goal epochs), then the random ones
        print(gp_cfg(0.015, 0.8, 0.3, 1.0, 0.7, 0.02, 7))
    if kind == "gpshape":
        # the goal by GP as compare runs it, then 7 explorations (8 trials an epoch) with 3
        # goal epochs
        print(gpshape_cfg(52.0, 40.0, 53.0, 1.2, 10, 6, 'true', 0.6, 1, 0.4, 0.01, 1.0, 0.1, 1.0, 0.5, 0.03, 4))
        print(gpshape_cfg(52.0, 40.0, 53.0, 1.2, 10, 7, 'false', 0.6, 1, 0.4, 0.01, 1.0, 0.1, 1.0, 0.5, 0.03, 3))
    for _ in range(count):
        print(make())
