"""The neural networks and their files: the foundation transformer (`transformer`) and model folders
(`model_folder`: safetensors weights + JSON config, the released ``baselines/<release>/``).

Below the trainer (`dynfm.training`) and the predictors (`dynfm.models`), which both use them.
"""
