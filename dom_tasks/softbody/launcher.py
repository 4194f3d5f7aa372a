"""Replayed Warp launches and host-visible per-env buffers: what keeps the solver's per-step overhead small.

A ``wp.launch`` packs every argument on every call: on the CPU 23 us for a kernel of five arguments, against
6 us for the replay of its record through :class:`Launcher`, key included (``tools/bench_softbody.py --parts``);
a control-step solve launched some 50 kernels. :class:`Launcher` records each distinct
launch once (``wp.launch(record_cmd=True)``) and replays it (``Launch.launch()``, 3-5 us). That pays only
where the arguments are the same objects from call to call, so the solver keeps its per-env scalars in
:class:`HostArray` buffers, written from NumPy in place, instead of a fresh ``wp.array`` per call.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import warp as wp


class Launcher:
    """Launches Warp kernels on ``device``, recording each (kernel, dim, arguments) the first time and replaying
    the record after.

    Arrays are told apart by identity (a record keeps its arguments alive, so an identity is not reused
    while its record exists), scalars and vectors by value. A launch with fresh arrays records anew; past
    ``max_records`` records all are dropped and recording starts over (a caller that allocates per call
    pays the recording, about what ``wp.launch`` costs, and nothing grows without bound).
    """

    def __init__(self, device, max_records: int = 256):
        self.device = wp.get_device(device)
        self.max_records = max_records
        self._records: dict[tuple, tuple[wp.Launch, Sequence]] = {}

    def __call__(self, kernel, dim: int, inputs: Sequence) -> None:
        key = (kernel, dim, *(_identity(a) for a in inputs))
        record = self._records.get(key)
        if record is None:
            if len(self._records) >= self.max_records:
                self._records.clear()
            record = (wp.launch(kernel, dim, inputs=list(inputs), device=self.device, record_cmd=True), inputs)
            self._records[key] = record
        record[0].launch()

    @property
    def num_records(self) -> int:
        return len(self._records)


def _identity(argument) -> tuple:
    if isinstance(argument, wp.array):
        return ("array", id(argument))
    if isinstance(argument, (bool, int, float)):
        return (type(argument), argument)
    if hasattr(argument, "value"):  # a Warp scalar, e.g. wp.float64(x)
        return (type(argument), argument.value)
    return (type(argument), tuple(argument))  # a Warp vector or matrix


class HostArray:
    """A Warp array of a fixed shape with a NumPy face, written and read in place between launches.

    On the CPU the Warp array aliases a NumPy array (no copies at all); on CUDA :meth:`write` assigns and
    :meth:`read` copies back (each a device transfer).

    Attributes:
        array: the Warp array, the same object for the buffer's life (what :class:`Launcher` records).
    """

    def __init__(self, shape, dtype, device, fill: float = 0.0):
        device = wp.get_device(device)
        self._dtype = wp.dtype_to_numpy(dtype)
        self._host = np.full(shape, fill, dtype=self._dtype) if device.is_cpu else None
        self.array = (wp.array(self._host, dtype=dtype, device=device, copy=False) if device.is_cpu
                      else wp.full(shape, fill, dtype=dtype, device=device))

    def write(self, values) -> wp.array:
        """Set the buffer to ``values`` (broadcast to its shape); return :attr:`array`."""
        if self._host is not None:
            self._host[...] = values
        else:
            self.array.assign(np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype=self._dtype),
                                                                   self.array.shape)))
        return self.array

    def read(self) -> np.ndarray:
        """A copy of the buffer's values."""
        return self._host.copy() if self._host is not None else self.array.numpy()
