"""Write ``examples/street.yaml`` (+ ``street.pgm``): a 60 m x 40 m street with parked cars and a side
street, the map the README's example plans on. Run: ``python examples/make_street.py``."""

from pathlib import Path

import numpy as np

from nnwarmstart import OccupancyGrid


def street() -> OccupancyGrid:
    grid = OccupancyGrid(np.zeros((200, 300), bool), 0.2, (0.0, 0.0))
    grid = grid.with_box(0.0, 60.0, 0.0, 11.5)             # buildings below the road
    grid = grid.with_box(0.0, 37.0, 23.5, 40.0)            # buildings above, left of the side street
    grid = grid.with_box(47.0, 60.0, 23.5, 40.0)           # and right of it
    for x in (2.0, 8.5, 15.0, 27.5, 34.0, 46.0, 52.5):     # parked cars along the lower kerb
        grid = grid.with_box(x, x + 4.5, 11.7, 13.5)
    for x in (4.0, 10.5, 17.0, 23.5):                      # and along the upper one
        grid = grid.with_box(x, x + 4.5, 21.5, 23.3)
    return grid


if __name__ == "__main__":
    street().to_ros_yaml(Path(__file__).with_name("street.yaml"))
