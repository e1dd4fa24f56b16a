"""The real map fixtures in the real data folder (tests/helpers/paths.py: REAL_DATA): the four HD
maps the BEV world uses (thesis 4.3.1) and the OSM extracts (thesis 3.3.1)."""

from tests.helpers.paths import REAL_DATA

HD_DIR = REAL_DATA / "hd_maps"
SD_DIR = REAL_DATA / "sd_maps"
KARLSRUHE = HD_DIR / "lanelet2_karlsruhe_mapping_example.osm"
ANGLET = HD_DIR / "FRA_Anglet-1_1_T-1.xml"
A9 = HD_DIR / "DEU_A9-3_1_T-1.xml"
STARNBERG = HD_DIR / "DEU_Starnberg-1_1_T-1.xml"
HD_FILES = [KARLSRUHE, ANGLET, A9, STARNBERG]
# the BEV world's split (configs/world/bev.yaml): train maps and the others
TRAIN_MAPS = {"lanelet2_karlsruhe_mapping_example": KARLSRUHE, "DEU_A9-3_1_T-1": A9}
OTHER_MAPS = {"FRA_Anglet-1_1_T-1": ANGLET, "DEU_Starnberg-1_1_T-1": STARNBERG}
OAKLAND = SD_DIR / "West-Oakland.osm.bz2"
