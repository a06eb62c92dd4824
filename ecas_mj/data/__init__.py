"""The ETH/UCY data: its facts (0.4 s step, 8 observed and 12 predicted steps), scene files, splits, scene areas."""

from ecas_mj.data.eth_ucy import (DT, ENV_VAR, ETH_REAL_DT, FRAME_STEP, OBS_LEN, PRED_LEN, SCENE_ALIASES, SCENE_AREAS,
                                  SCENES, SEQ_LEN, SPLIT_TEST_SCENES, SPLITS, DataFormatError, DataNotFoundError,
                                  SceneTracks, canonical_scene, file_dt, read_scene_file, resolve_data_dir, scene_areas,
                                  scene_dt, scene_file, split_files, split_of_scene, split_test_dt)

__all__ = ["DT", "ENV_VAR", "ETH_REAL_DT", "FRAME_STEP", "OBS_LEN", "PRED_LEN", "SCENE_ALIASES", "SCENE_AREAS", "SCENES",
           "SEQ_LEN", "SPLIT_TEST_SCENES", "SPLITS", "DataFormatError", "DataNotFoundError", "SceneTracks",
           "canonical_scene", "file_dt", "read_scene_file", "resolve_data_dir", "scene_areas", "scene_dt", "scene_file",
           "split_files", "split_of_scene", "split_test_dt"]
