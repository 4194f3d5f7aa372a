"""Replayed launches compute what ``wp.launch`` computes, with the buffers' current contents; a launch with new
arrays or values records anew, and the records stay bounded."""

import numpy as np
import warp as wp

from dom_tasks.softbody import node_kernels as nk
from dom_tasks.softbody.launcher import HostArray, Launcher

wp.init()


def test_a_replayed_launch_reads_the_buffers_as_they_are_now():
    launch = Launcher("cpu")
    x = wp.array(np.arange(12.0).reshape(4, 3), dtype=wp.vec3d)
    direction = wp.array(np.ones((4, 3)), dtype=wp.vec3d)
    alpha = HostArray(2, wp.float64, "cpu")
    out = wp.zeros_like(x)
    for values in ([1.0, 2.0], [-0.5, 3.0], [0.0, 0.0]):
        launch(nk.line_step_kernel, 4, [x, direction, alpha.write(values), 2, out])
        expected = np.arange(12.0).reshape(4, 3) + np.repeat(values, 2)[:, None]
        np.testing.assert_array_equal(out.numpy(), expected)
    assert launch.num_records == 1


def test_new_arrays_or_values_record_anew_and_the_records_stay_bounded():
    launch = Launcher("cpu", max_records=3)
    x = wp.array(np.ones((2, 3)), dtype=wp.vec3d)
    alpha = HostArray(1, wp.float64, "cpu", fill=2.0)
    outs = [wp.zeros_like(x) for _ in range(5)]
    launch(nk.line_step_kernel, 2, [x, x, alpha.array, 2, outs[0]])
    launch(nk.line_step_kernel, 2, [x, x, alpha.array, 2, outs[0]])
    assert launch.num_records == 1
    launch(nk.line_step_kernel, 2, [x, x, alpha.array, 1, outs[1]])  # another value: another record
    assert launch.num_records == 2
    for out in outs[2:]:
        launch(nk.line_step_kernel, 2, [x, x, alpha.array, 2, out])
        np.testing.assert_array_equal(out.numpy(), 3.0 * np.ones((2, 3)))
    assert launch.num_records <= 3


def test_a_host_array_writes_broadcasts_and_reads_copies():
    buffer = HostArray((2, 3), wp.float64, "cpu", fill=7.0)
    np.testing.assert_array_equal(buffer.read(), np.full((2, 3), 7.0))
    buffer.write([1.0, 2.0, 3.0])
    read = buffer.read()
    np.testing.assert_array_equal(buffer.array.numpy(), np.tile([1.0, 2.0, 3.0], (2, 1)))
    read[:] = 0.0  # a copy: the buffer keeps its values
    np.testing.assert_array_equal(buffer.read(), np.tile([1.0, 2.0, 3.0], (2, 1)))
