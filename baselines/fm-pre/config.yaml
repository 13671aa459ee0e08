# How `fm-pre` is built: dynfm.models.get("fm-pre") loads model.safetensors + model config
# (config.json) from this folder, or from checkpoint= / $DYNFM_FM_PRE. Zero-shot: fit does nothing.
model: fm-pre
kind: zero-shot
options: {}
# How the weights in this folder were made (see README.md for the budget and the losses):
pretraining:
  command: >-
    dynfm train pretrain --dataset rkhs-pretrain --preset bench20k --model fm-3.4m
    --out runs/fm-pre-v1 --steps 450 --batch-size 64 --lr 1e-3 --warmup-steps 40
    --max-seconds 780 --ckpt-every 50 --val-every 50 --log-every 10 --precision fp32
    --threads 2 --seed 0 --release baselines/fm-pre --release-dtype bf16
