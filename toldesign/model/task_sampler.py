"""A streamed task workspace, chunk by chunk: poses drawn counter-based, solved where made.

A cell or pose list too large to hold (`Bound.streamed`: poses x the branches a pose may
have over `workspace.IN_MEMORY`) keeps `workspace.Sampler`'s protocol, so that the streamed
passes (`analysis.streaming`, `synthesis.scale`) and a Dask cluster's parts take it as they
take a joint box: chunk k holds poses [k P, (k + 1) P), P = CHUNK / the branches a pose may
have, its unit points drawn alone (`workspace.chunk_at`), their inverse kinematics solved by
whoever makes the chunk (a thread, a worker), its configurations numbered from k x CHUNK on
so that each keeps one number in every pass.
"""

from dataclasses import dataclass, replace

import numpy as np

from ..kinematics import workspace

__all__ = ["TaskSampler"]


@dataclass(frozen=True)
class TaskSampler:
    """A task workspace's chunks (see the module's docstring), `part` k of n only."""

    bound: object  # task_space.Bound
    part: tuple[int, int] = (0, 1)
    unit = "poses"
    counter_based = True

    @property
    def per_chunk(self) -> int:
        return workspace.CHUNK // self.bound.slots

    @property
    def size(self) -> int:
        return self.bound.poses

    def starts(self) -> range:
        k, n = self.part
        chunks = -(-self.size // self.per_chunk)
        return range(k * workspace.CHUNK, chunks * workspace.CHUNK, n * workspace.CHUNK)

    def weight(self, start: int) -> int:
        """The poses of the chunk at `start` (what progress counts)."""
        first = start // workspace.CHUNK * self.per_chunk
        return min(self.per_chunk, self.size - first)

    def chunk_at(self, start: int) -> np.ndarray:
        first = start // workspace.CHUNK * self.per_chunk
        count = min(self.per_chunk, self.size - first)
        b = self.bound
        parts = (b.of_unit(b.cell_units(first, count)) if b.spec.kind == "cell"
                 else b.poses_at(first, count))
        return b.solve(*parts, first_pose=first).configurations

    def chunks(self):
        for start in self.starts():
            yield start, self.chunk_at(start)

    def parts(self, count: int) -> list["TaskSampler"]:
        return [replace(self, part=(k, count)) for k in range(count)]

    def sample(self) -> np.ndarray:
        return np.vstack([Q for _, Q in self.chunks()])
