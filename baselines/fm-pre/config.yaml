# How `fm-pre` is built: dynfm.models.get("fm-pre") loads model.safetensors + model config
# (config.json) from this folder, or from checkpoint= / $DYNFM_FM_PRE. Zero-shot: fit does nothing.
model: fm-pre
kind: zero-shot
options: {}
# How the weights in this folder were made (see README.md for the budget and the losses):
pretraining:
  command: >-
    dynfm train pretrain --dataset rkhs-pretrain --model fm-3.4m --out runs/fm-pre-long
    --steps 4500 --batch-size 64 --lr 1e-3 --warmup-steps 200 --max-seconds 4000
    --ckpt-every 250 --val-every 250 --log-every 50 --precision auto --threads 1 --seed 0
    --release baselines/fm-pre --release-dtype bf16
  steps: 4500
  tokens: 18432000
  wall_seconds: 3542
