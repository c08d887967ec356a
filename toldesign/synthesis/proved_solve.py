"""`solve --prove`: an allocation proved to hold, not only sampled or searched.

After the certified solve (`synthesis.certify`: the samples plus what a search of the joint
box finds), each answer is proved (`synthesis.prove`). What is left over 1 is the proof's
own gap and the error's second-order part, which adding configurations cannot remove:

- along a ray t = t0 + P k s, the scale shrinks by the largest proved excess (the error is
  homogeneous of degree one in s to first order: s -> s / upper), proved again, until every
  envelope is proved <= 1;
- a min-cost or max-volume optimum: each envelope proved over 1 is shrunk by its excess (its
  limits divided by its upper bound, a margin), the certified program solved again, and the
  answer proved against the envelopes as given, until every one is proved <= 1.

Either stops after ROUNDS rounds with an error that says how far it got. `Proved` keeps the
price of the proof: the sampled, certified and proved tolerances (and costs).
"""

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SolverError
from .prove import Proof, prove

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["ROUNDS", "Proved", "prove_solution"]

ROUNDS = 6


@dataclass(frozen=True)
class Proved:
    """One result proved: its tolerances (and cost), the last proof, how many rounds, and the
    factor each envelope's limits were shrunk by (1: as given)."""

    tolerances: np.ndarray
    total_cost: float | None
    proof: Proof
    rounds: int
    shrink: list[float]

    def to_dict(self, joint_names) -> dict:
        return {"tolerances": dict(zip(joint_names, self.tolerances.tolist(), strict=True)),
                "total_cost": self.total_cost, "rounds": self.rounds, "shrink": self.shrink,
                "proof": self.proof.to_dict()}


def prove_solution(problem: "Problem", solution, budget: float, gap: float,
                   solve_certified) -> list[Proved]:
    """Prove every result of a certified `solution` (module docstring). `solve_certified`
    solves a problem with other envelopes the same way (returns a Solution)."""
    t0 = np.asarray(problem.allocation.fixed, dtype=float)
    out = []
    for k, result in enumerate(solution.results):
        if problem.allocation.objective == "ray":
            out.append(_ray(problem, result.tolerances, t0, budget, gap))
        else:
            out.append(_optimum(problem, result, k, budget, gap, solve_certified))
    return out


def _proof(problem: "Problem", t: np.ndarray, budget: float, gap: float) -> Proof:
    return prove(problem, problem.robot, problem.envelopes, t, budget, gap,
                 problem.workspace.configurations)


def _ray(problem: "Problem", t: np.ndarray, t0: np.ndarray, budget: float,
         gap: float) -> Proved:
    scale = 1.0
    for rounds in range(1, ROUNDS + 1):
        tolerances = t0 + (t - t0) * scale
        proof = _proof(problem, tolerances, budget, gap)
        if proof.status == "proved":
            return Proved(tolerances, None, proof, rounds, [1.0] * len(problem.envelopes))
        scale /= max(e.upper for e in proof.envelopes)
    raise SolverError(_unsettled(proof))


def _optimum(problem: "Problem", result, index: int, budget: float, gap: float,
             solve_certified) -> Proved:
    shrink = np.ones(len(problem.envelopes))
    for rounds in range(1, ROUNDS + 1):
        proof = _proof(problem, result.tolerances, budget, gap)
        if proof.status == "proved":
            return Proved(result.tolerances, result.total_cost, proof, rounds,
                          shrink.tolist())
        uppers = np.array([e.upper for e in proof.envelopes])
        shrink = shrink / np.maximum(uppers, 1.0)
        envelopes = [replace(e, limits=tuple(np.asarray(e.limits) * f))
                     for e, f in zip(problem.envelopes, shrink, strict=True)]
        result = solve_certified(problem.with_envelopes(envelopes)).results[index]
    raise SolverError(_unsettled(proof))


def _unsettled(proof: Proof) -> str:
    worst = max(proof.envelopes, key=lambda e: e.upper)
    return (f"solve --prove did not settle in {ROUNDS} rounds: envelope [{worst.index}] "
            f"still proved only below {worst.upper:.6g} (lower bound {worst.lower:.6g}); "
            "give --prove a larger --budget or a smaller --gap")
