"""Run under ``mpiexec -n N`` by tests/test_mpi.py: the PETSc backend on N ranks.

``python mpi_check.py WORKDIR PART``: reads ``WORKDIR/cases.json`` (images written
by the test as HDF5), writes ``WORKDIR/PART-<N>.json`` from rank 0:

* ``solve``: k, unknowns, connected porosity and iterations of every case, bc and
  axis, each rank reading its slab through a file object that records the byte
  ranges it read (and the HDF5 chunk ranges of every layer, to check them);
* ``connect``: the connected pore space and pinned pressures of random images,
  found across the ranks, gathered and compared with :mod:`voxperm.porespace`.
"""
import io
import json
import sys
from pathlib import Path

import numpy as np


class CountingFile(io.FileIO):
    """A binary file that records every (offset, length) read from it."""

    def __init__(self, path):
        super().__init__(path, "rb")
        self.reads = []

    def readinto(self, b):
        pos = self.tell()
        n = super().readinto(b)
        self.reads.append((pos, n or 0))
        return n

    def read(self, size=-1):
        pos = self.tell()
        data = super().read(size)
        self.reads.append((pos, len(data)))
        return data


def chunk_ranges(path):
    """Byte range of the chunk of every x-layer of the dataset ``image``."""
    import h5py

    with h5py.File(path, "r") as f:
        ds = f["image"]
        assert ds.chunks == (1,) + ds.shape[1:], ds.chunks
        out = []
        for i in range(ds.shape[0]):
            info = ds.id.get_chunk_info_by_coord((i, 0, 0))
            out.append((int(info.byte_offset), int(info.size)))
        return out


def solve_part(work, comm):
    from voxperm.stokes.petsc import petsc_permeability

    cases = json.loads((work / "cases.json").read_text())
    out = []
    for case in cases["solve"]:
        for bc in case["bcs"]:
            for axis in case["axes"]:
                fobj = CountingFile(work / case["file"])
                r = petsc_permeability(fobj, axis=axis, bc=bc, rtol=case["rtol"])
                reads = comm.gather(fobj.reads, root=0)
                fobj.close()
                a = r.axes[axis]
                out.append(dict(name=case["name"], bc=bc, axis=axis, k_m2=a.k_m2, dofs=a.dofs,
                                connected_porosity=a.connected_porosity, iterations=a.iterations,
                                reason=a.solver_reason, residual=a.relative_residual,
                                reads=reads, ranks=r.ranks, mem=r.peak_memory_per_rank_mb))
    chunks = {c["file"]: chunk_ranges(work / c["file"]) for c in cases["solve"]} if comm.rank == 0 else None
    return dict(solve=out, chunks=chunks)


def connect_part(work, comm):
    from voxperm.io.slabs import split_layers
    from voxperm.porespace import flowing_fluid, percolating_fluid_periodic
    from voxperm.stokes.mac import pressure_unknowns
    from voxperm.stokes.slabs import Slab, connected_slab

    cases = json.loads((work / "cases.json").read_text())["connect"]
    out = []
    for c in cases:
        rng = np.random.default_rng(c["seed"])
        pore = rng.random(c["shape"]) < c["porosity"]
        for y, z in c.get("tubes", []):       # straight channels along x: separate windings
            pore[:, y, z] = True
        slab = Slab(comm.rank, comm.size, split_layers(pore.shape[0], comm.size), pore.shape)
        for bc in ("walls", "periodic"):
            for axis in range(3):
                fluid, pinned = connected_slab(pore[slab.x0:slab.x1], slab, bc, axis, comm)
                parts = comm.gather((fluid, pinned), root=0)
                if comm.rank:
                    continue
                fl = np.concatenate([p[0] for p in parts])
                pn = np.concatenate([p[1] for p in parts])
                ref = flowing_fluid(pore, axis) if bc == "walls" else percolating_fluid_periodic(pore, axis)
                ref_pin = np.zeros_like(ref)
                if bc == "periodic":
                    ref_pin = ref & (pressure_unknowns(ref, True)[0] < 0)
                out.append(dict(seed=c["seed"], bc=bc, axis=axis, voxels=int(ref.sum()),
                                same_fluid=bool((fl == ref).all()), same_pins=bool((pn == ref_pin).all()),
                                pins=int(ref_pin.sum())))
    return dict(connect=out)


def main():
    work, part = Path(sys.argv[1]), sys.argv[2]
    import petsc4py
    petsc4py.init()
    from petsc4py import PETSc

    comm = PETSc.COMM_WORLD.tompi4py()
    res = solve_part(work, comm) if part == "solve" else connect_part(work, comm)
    if comm.rank == 0:
        (work / f"{part}-{comm.size}.json").write_text(json.dumps(res))


if __name__ == "__main__":
    main()
