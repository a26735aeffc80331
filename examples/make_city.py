"""Write ``examples/city.yaml`` (+ ``city.png``): a 150 m x 150 m city map at 0.25 m cells from the project's
generator (:mod:`nnwarmstart.scenarios.city`, seed 11), the map ``nnws drive`` examples drive on. Run:
``python examples/make_city.py``."""

from pathlib import Path

import yaml

from nnwarmstart.scenarios.city import city_map

SEED, SIZE_M, RESOLUTION = 11, 150.0, 0.25


def main() -> Path:
    here = Path(__file__).parent
    grid = city_map(SEED, SIZE_M, RESOLUTION, style="grid")
    grid.to_image(here / "city.png")
    meta = {"image": "city.png", "resolution": RESOLUTION, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196}
    path = here / "city.yaml"
    path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return path


if __name__ == "__main__":
    main()
