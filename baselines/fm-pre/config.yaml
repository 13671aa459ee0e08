# How `fm-pre` is built: dynfm.models.get("fm-pre") loads model.safetensors + model config
# (config.json) from this folder, or from checkpoint= / $DYNFM_FM_PRE. Zero-shot: fit does nothing.
model: fm-pre
kind: zero-shot
options: {}
# How the weights in this folder were made (see README.md for the budget and the losses):
pretraining:
  command: >-
    dynfm train pretrain --dataset rkhs-pretrain --preset bench20k --model fm-3.4m
    --out runs/fm-pre-v2 --steps 900 --batch-size 64 --lr 1e-3 --warmup-steps 60
    --max-seconds 780 --ckpt-every 100 --val-every 100 --log-every 10 --precision auto
    --threads 2 --seed 0 --release baselines/fm-pre --release-dtype bf16
  steps: 900
  tokens: 3686400
  wall_seconds: 494
