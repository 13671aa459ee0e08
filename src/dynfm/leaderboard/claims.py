"""The claims table: each finding of the paper (docs/paper.md, "What the paper specifies") against the results.

Each claim is turned into a test on the aggregated entries (`tables.Entry`) of one protocol and
gets a verdict — ``holds``, ``fails`` or ``not measured`` (the models or datasets it needs have
no results) — with the numbers that decided it, so a reader can check the verdict. The roles
(Ft, Pre, LR, FNN, ST) are built-in submissions named by a `Roles`: one set per recipe of the
transformers (the first, ``fm-ft-r1`` / ``fm-pre-r1``; the second, ``fm-ft`` / ``fm-pre``),
each against this project's ``lr`` / ``fnn`` or the paper's ``lr-paper`` / ``fnn-paper``
(`ROLE_SETS`); `shown` says which of them a protocol has the results for.
Where the paper's wording is qualitative, the test is stated in the table:

* "lowest median MSE / narrowest range at every fraction": Ft against every other trained,
  ranked model at the same fraction, on every dataset Ft was run on; range = max − min (the
  paper's "range of MSE values across the worst and best runs"), measured only with ≥ 2 repeats;
* "Pre beats LR on the fixed cart-pole": Pre's zero-shot median below LR's at every fraction;
* "comparable to the FNN at low data": Pre's median at most 2× the FNN's at the smallest fraction;
* "weak where actions matter": on every dataset with inputs, Pre's median above those of Ft and
  the FNN at the smallest fraction ("not competitive");
* "the best ST run can beat Ft at 100 % on hardware, while Ft's median stays better": on the
  hardware cart-pole at fraction 1, min(ST) < min(Ft) and median(Ft) < median(ST).

Two questions beyond the paper, about ``fm-pre-control`` (pretraining continued on fields with
an input) against ``fm-pre-r1`` (the same budget on autonomous fields) — first-recipe experiments,
so they compare with the first recipe's models whatever the roles:

* X1 "controlled pretraining helps zero-shot where actions matter": median(Pre-control) <
  median(Pre) on every dataset with inputs;
* X2 "... and after fine-tuning": median(Ft-control) < median(``fm-ft-r1``) at the smallest
  fraction of every dataset with inputs;
* X3 "pretraining on mechanical fields with inputs (``rkhs-mech``) makes zero-shot prediction
  useful where actions matter": median(``fm-pre-mech``) below both persistence's and the roles'
  Pre's, zero-shot, on every actuated dataset, the held-out IP02 rig included; X3b the same for
  ``fm-pre-mech-bounded`` (the same weights, the in-context fit's rollout bounded).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from dynfm.leaderboard.tables import Entry, fmt, pct

FT_CTL, PRE_CTL = "fm-ft-control", "fm-pre-control"
PRE_MECH, PRE_MECH_BOUNDED, PERSISTENCE = "fm-pre-mech", "fm-pre-mech-bounded", "persistence"
FIXED = "cartpole-fixed-zero"
WITH_ACTIONS = ("cartpole-random-pink", "cartpole-hw", "furuta-qube-hw")
ACTUATED = (*WITH_ACTIONS, "cartpole-ip02-hw")  # X3 adds the held-out rig, scored zero-shot
HW_CARTPOLE = "cartpole-hw"
HOLDS, FAILS, NOT_MEASURED = "holds", "fails", "not measured"


@dataclass(frozen=True)
class Roles:
    """Which submissions play the paper's roles: Ft (fine-tuned), Pre (zero-shot), LR, FNN, ST."""

    ft: str
    pre: str
    lr: str
    fnn: str
    st: str
    recipe: str = ""  # what the reader is told: "first recipe", "second recipe"

    @property
    def title(self) -> str:
        """``first recipe (fm-ft-r1, fm-pre-r1) vs lr, fnn``: what a claims table is about."""
        who = f"({self.ft}, {self.pre}) vs {self.lr}, {self.fnn}"
        return f"{self.recipe} {who}" if self.recipe else who

    @property
    def slug(self) -> str:
        """``fm-ft-r1-vs-lr``: an id for the table of this role set."""
        return f"{self.ft}-vs-{self.lr}"


FIRST_RECIPE = Roles(ft="fm-ft-r1", pre="fm-pre-r1", lr="lr", fnn="fnn", st="st-r1", recipe="first recipe")
FIRST_RECIPE_VS_PAPER = Roles(
    ft="fm-ft-r1", pre="fm-pre-r1", lr="lr-paper", fnn="fnn-paper", st="st-r1", recipe="first recipe"
)
SECOND_RECIPE = Roles(ft="fm-ft", pre="fm-pre", lr="lr", fnn="fnn", st="st", recipe="second recipe")
SECOND_RECIPE_VS_PAPER = Roles(
    ft="fm-ft", pre="fm-pre", lr="lr-paper", fnn="fnn-paper", st="st", recipe="second recipe"
)
ROLE_SETS = (FIRST_RECIPE, FIRST_RECIPE_VS_PAPER, SECOND_RECIPE, SECOND_RECIPE_VS_PAPER)


@dataclass
class Claim:
    id: str
    finding: str
    test: str
    verdict: str
    evidence: str


def _base(ds: str) -> str:
    """``cartpole-hw@v1+small`` → ``cartpole-hw``: claims are about a system, any version or preset."""
    return ds.split("@")[0]


class _View:
    def __init__(self, entries: list[Entry], protocol: str) -> None:
        self.e = [e for e in entries if e.protocol == protocol and e.median is not None]

    def get(self, model: str, ds_base: str, frac: float) -> list[Entry]:
        return [e for e in self.e if e.model == model and _base(e.dataset) == ds_base and e.fraction == frac]

    def one(self, model: str, ds_base: str, frac: float) -> Entry | None:
        got = self.get(model, ds_base, frac)
        return got[0] if got else None

    def datasets_of(self, model: str) -> list[str]:
        return sorted({_base(e.dataset) for e in self.e if e.model == model})

    def fracs(self, ds_base: str) -> list[float]:
        return sorted({e.fraction for e in self.e if _base(e.dataset) == ds_base and e.fraction > 0})


def shown(entries: list[Entry], protocol: str, role_sets: tuple[Roles, ...] = ROLE_SETS) -> list[Roles]:
    """The role sets worth a claims table in ``protocol``: those whose Ft has results there and at
    least one of whose baselines (LR, FNN) has; the others would only say "not measured"."""
    have = {e.model for e in _View(entries, protocol).e}
    return [r for r in role_sets if r.ft in have and (r.lr in have or r.fnn in have)]


def _ft_best_everywhere(
    v: _View, roles: Roles, stat: Callable[[Entry], float], what: str, min_runs: int = 1
) -> tuple[str, str]:
    FT = roles.ft  # the paper's role names, upper case as in the docstring
    checks, losses = 0, []
    for ds in v.datasets_of(FT):
        for f in v.fracs(ds):
            ft = v.one(FT, ds, f)
            if ft is None or ft.n < min_runs:
                continue
            # every other trained, ranked model is a rival, the other recipe's Ft included
            rivals = [
                e
                for e in v.e
                if _base(e.dataset) == ds and e.fraction == f and e.model != FT and e.ranked and e.n >= min_runs
            ]
            if not rivals:
                continue
            checks += 1
            best = min(rivals, key=stat)
            if stat(best) <= stat(ft):
                losses.append(f"{ds} {pct(f)}: {best.model} {fmt(stat(best))} ≤ Ft {fmt(stat(ft))}")
    if not checks:
        runs = f" with at least {min_runs} repeats" if min_runs > 1 else ""
        return NOT_MEASURED, f"needs {FT} and another trained model at the same fraction{runs}"
    if losses:
        return FAILS, f"Ft is not the {what} in {len(losses)} of {checks} cells: " + "; ".join(losses[:4])
    return HOLDS, f"Ft has the {what} in all {checks} (dataset, fraction) cells"


def _tally(checks: int, notes: list[str], bad: list[str], missing: str, bad_says: str) -> tuple[str, str]:
    """A per-dataset claim's verdict: not measured without a check, fails if any dataset is bad."""
    if not checks:
        return NOT_MEASURED, missing
    return (FAILS if bad else HOLDS), "; ".join(notes) + (f" — {bad_says} {', '.join(bad)}" if bad else "")


def evaluate(entries: list[Entry], protocol: str, roles: Roles) -> list[Claim]:
    """The claims table of one protocol, with ``roles`` playing Ft, Pre, LR, FNN and ST."""
    FT, PRE, LR, FNN, ST = roles.ft, roles.pre, roles.lr, roles.fnn, roles.st  # the paper's role names
    v = _View(entries, protocol)
    out = []

    verdict, ev = _ft_best_everywhere(v, roles, lambda e: e.median, "lowest median MSE")
    out.append(
        Claim(
            "F1",
            "The fine-tuned model (Ft) has the lowest median MSE at every data fraction.",
            "median(Ft) < median(every other trained model), each dataset and fraction",
            verdict,
            ev,
        )
    )
    verdict, ev = _ft_best_everywhere(v, roles, lambda e: e.max - e.min, "narrowest MSE range", min_runs=2)
    out.append(
        Claim(
            "F2",
            "Ft has the narrowest MSE range (worst − best run) at every data fraction.",
            "max − min over repeats of Ft < that of every other trained model",
            verdict,
            ev,
        )
    )

    # F3: Pre beats LR on the fixed cart-pole
    pre = v.one(PRE, FIXED, 0.0)
    lrs = [v.one(LR, FIXED, f) for f in v.fracs(FIXED)]
    lrs = [e for e in lrs if e is not None]
    if pre is None or not lrs:
        verdict, ev = NOT_MEASURED, f"needs {PRE} and {LR} on {FIXED}"
    else:
        worse = [e for e in lrs if e.median <= pre.median]
        verdict = FAILS if worse else HOLDS
        ev = f"Pre {fmt(pre.median)} vs {LR} " + ", ".join(f"{fmt(e.median)} at {pct(e.fraction)}" for e in lrs)
    out.append(
        Claim(
            "F3",
            "The pretrained model (Pre), zero-shot, beats linear regression on the fixed cart-pole.",
            f"median(Pre, 0 %) < median({LR}) at every fraction, {FIXED}",
            verdict,
            ev,
        )
    )

    # F4: Pre comparable to the FNN at low data (fixed cart-pole)
    fr = v.fracs(FIXED)
    fnn = v.one(FNN, FIXED, fr[0]) if fr else None
    if pre is None or fnn is None:
        verdict, ev = NOT_MEASURED, f"needs {PRE} and {FNN} on {FIXED}"
    else:
        ratio = pre.median / fnn.median
        verdict = HOLDS if ratio <= 2.0 else FAILS
        ev = f"Pre {fmt(pre.median)} / {FNN} {fmt(fnn.median)} at {pct(fnn.fraction)} = {ratio:.2f}"
    out.append(
        Claim(
            "F4",
            "Pre is comparable to the FNN at low data on the fixed cart-pole.",
            f"median(Pre) ≤ 2 × median({FNN}) at the smallest fraction, {FIXED}",
            verdict,
            ev,
        )
    )

    # F5: Pre weak where actions matter
    checks, fails, notes = 0, [], []
    for ds in WITH_ACTIONS:
        p = v.one(PRE, ds, 0.0)
        fr = v.fracs(ds)
        if p is None or not fr:
            continue
        rivals = [e for e in (v.one(FT, ds, fr[0]), v.one(FNN, ds, fr[0])) if e is not None]
        if not rivals:
            continue
        checks += 1
        notes.append(f"{ds}: Pre {fmt(p.median)} vs " + ", ".join(f"{e.model} {fmt(e.median)}" for e in rivals))
        if any(p.median <= e.median for e in rivals):  # Pre as good as a trained model: competitive
            fails.append(ds)
    verdict, ev = _tally(
        checks, notes, fails, f"needs {PRE} and {FT} or {FNN} on a dataset with inputs", "Pre competitive on"
    )
    out.append(
        Claim(
            "F5",
            "Pre is weak where actions matter (it was pretrained with u ≡ 0).",
            f"median(Pre) > median(Ft) and median({FNN}) at the smallest fraction, each dataset with inputs",
            verdict,
            ev,
        )
    )

    # F6: hardware, 100 %: best ST run beats Ft, Ft's median stays better
    st, ft = v.one(ST, HW_CARTPOLE, 1.0), v.one(FT, HW_CARTPOLE, 1.0)
    if st is None or ft is None or min(st.n, ft.n) < 2:
        verdict, ev = NOT_MEASURED, f"needs {ST} and {FT} at 100 % on {HW_CARTPOLE}, at least 2 repeats each"
    else:
        a, b = st.min < ft.min, ft.median < st.median
        verdict = HOLDS if a and b else FAILS
        ev = (
            f"best run: {ST} {fmt(st.min)} vs Ft {fmt(ft.min)} ({f'{ST} better' if a else 'Ft better'}); "
            f"median: Ft {fmt(ft.median)} vs {ST} {fmt(st.median)} ({'Ft better' if b else f'{ST} better'})"
        )
    out.append(
        Claim(
            "F6",
            "On the hardware cart-pole at 100 % data, the best small-transformer run beats Ft, "
            "while Ft's median stays better.",
            f"min({ST}) < min(Ft) and median(Ft) < median({ST}), {HW_CARTPOLE}, fraction 1",
            verdict,
            ev,
        )
    )
    # X1, X2: first-recipe experiments (fm-pre-control continued the first recipe's stage 1), so
    # they are measured against the first recipe's models whichever recipe plays the roles
    out.append(_control_claim(v, "X1", PRE_CTL, FIRST_RECIPE.pre, smallest=False))
    out.append(_control_claim(v, "X2", FT_CTL, FIRST_RECIPE.ft, smallest=True))
    out.append(_mech_claim(v, PRE, "X3", PRE_MECH, ""))
    out.append(_mech_claim(v, PRE, "X3b", PRE_MECH_BOUNDED, f", with the in-context fit bounded ({PRE_MECH_BOUNDED})"))
    return out


def _mech_claim(v: _View, PRE: str, cid: str, model: str, how: str) -> Claim:
    """X3 (X3b): ``model`` zero-shot below both persistence and the roles' Pre on every actuated dataset."""
    checks, worse, notes = 0, [], []
    for ds in ACTUATED:
        mech, pers, pre = (v.one(m, ds, 0.0) for m in (model, PERSISTENCE, PRE))
        if mech is None or pers is None or pre is None:
            continue
        checks += 1
        notes.append(f"{ds}: {model} {fmt(mech.median)} vs {PERSISTENCE} {fmt(pers.median)}, {PRE} {fmt(pre.median)}")
        if mech.median >= min(pers.median, pre.median):
            worse.append(ds)
    verdict, ev = _tally(
        checks,
        notes,
        worse,
        f"needs {model}, {PERSISTENCE} and {PRE} zero-shot on a dataset with inputs",
        "not below both on",
    )
    return Claim(
        cid,
        "(beyond the paper) Pretraining on mechanical fields with inputs makes zero-shot prediction useful "
        f"where actions matter{how}.",
        f"median({model}) < median({PERSISTENCE}) and < median({PRE}) zero-shot, each actuated dataset "
        "(the IP02 rig included)",
        verdict,
        ev,
    )


def _control_claim(v: _View, cid: str, ctl: str, base: str, *, smallest: bool) -> Claim:
    """``ctl`` (pretrained with inputs) against ``base`` (u ≡ 0) on every dataset with inputs."""
    checks, worse, notes = 0, [], []
    for ds in WITH_ACTIONS:
        fr = v.fracs(ds)
        f = (fr[0] if fr else None) if smallest else 0.0
        if f is None:
            continue
        a, b = v.one(ctl, ds, f), v.one(base, ds, f)
        if a is None or b is None:
            continue
        checks += 1
        notes.append(f"{ds} {pct(f)}: {ctl} {fmt(a.median)} vs {base} {fmt(b.median)}")
        if a.median >= b.median:
            worse.append(ds)
    where = "at the smallest fraction" if smallest else "zero-shot"
    verdict, ev = _tally(checks, notes, worse, f"needs {ctl} and {base} on a dataset with inputs", "not better on")
    what = "fine-tuned" if smallest else "zero-shot"
    return Claim(
        cid,
        f"(beyond the paper) Pretraining on fields with an input helps {what} where actions matter.",
        f"median({ctl}) < median({base}) {where}, each dataset with inputs",
        verdict,
        ev,
    )
