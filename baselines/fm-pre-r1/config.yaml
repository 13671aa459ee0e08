# How `fm-pre-r1` is built (the first recipe; named fm-pre until 2026-12-15):
# dynfm.models.get("fm-pre-r1") loads model.safetensors + model config (config.json) from this
# folder, or from checkpoint= / $DYNFM_FM_PRE_R1. Zero-shot: fit does nothing.
model: fm-pre-r1
kind: zero-shot
options: {}
# How the weights in this folder were made (see README.md for the budget and the losses):
pretraining:                # README.md has the budget table (generated from config.json)
  stage1: >-
    dynfm train pretrain --dataset rkhs-pretrain --model fm-3.4m --out runs/fm-pre-long
    --steps 4500 --batch-size 64 --lr 1e-3 --warmup-steps 200 --max-seconds 4000
    --ckpt-every 250 --val-every 250 --log-every 50 --precision auto --threads 1 --seed 0
  stage2: >-
    dynfm train pretrain --dataset rkhs-pretrain@v1 --model fm-3.4m --init-from runs/fm-pre-long
    --out runs/fm-pre-cont --steps 8500 --batch-size 64 --lr 5e-4 --warmup-steps 200
    --max-seconds 8100 --ckpt-every 250 --val-every 250 --log-every 50 --precision auto
    --threads 1 --seed 1
  stage2_resumed: >-
    the same command with --steps 9300 --max-seconds 9000, plus
    --release baselines/fm-pre --release-dtype bf16 (this folder, named baselines/fm-pre
    until 2026-12-15)
