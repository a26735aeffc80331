"""The network's local window: its cells and where it lies in the start's frame (docs/design.md §2).

These constants are the one definition of the window; :mod:`nnwarmstart.grid` re-exports them, and the
resampling (:mod:`nnwarmstart.raster`) reads them from here, below the grid.
"""

#: The paper's local window: 128 x 128 cells of 0.2 m, the car 1.4 m from the rear edge (docs/design.md §2).
LOCAL_SIZE = 128
LOCAL_RESOLUTION = 0.2
LOCAL_REAR = 1.4
#: Origin (x, y) [m] of the local window in the start's frame: its lower-left corner.
LOCAL_ORIGIN = (-LOCAL_REAR, -LOCAL_SIZE * LOCAL_RESOLUTION / 2)
#: ``(xmin, xmax, ymin, ymax)`` [m] of the local window in the start's frame.
LOCAL_EXTENT = (LOCAL_ORIGIN[0], LOCAL_ORIGIN[0] + LOCAL_SIZE * LOCAL_RESOLUTION,
                LOCAL_ORIGIN[1], LOCAL_ORIGIN[1] + LOCAL_SIZE * LOCAL_RESOLUTION)
