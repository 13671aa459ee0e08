# How `fm-pre-control` is built: dynfm.models.get("fm-pre-control") loads model.safetensors +
# config.json from this folder, or from checkpoint= / $DYNFM_FM_PRE_CONTROL. Zero-shot: fit does nothing.
model: fm-pre-control
kind: zero-shot
options: {}
# How the weights in this folder were made (README.md has the budget and the losses). The first
# recipe: stage 1 is fm-pre-r1's first stage (the same run; baselines/fm-pre-r1, named fm-pre until
# 2026-12-15); stage 2 continues it on the controlled corpus.
pretraining:
  stage1: >-
    dynfm train pretrain --dataset rkhs-pretrain --model fm-3.4m --out runs/fm-pre-long
    --steps 4500 --batch-size 64 --lr 1e-3 --warmup-steps 200 --max-seconds 4000
    --ckpt-every 250 --val-every 250 --log-every 50 --precision auto --threads 1 --seed 0
  stage2: >-
    dynfm train pretrain --dataset rkhs-control@v1 --model fm-3.4m --init-from runs/fm-pre-long
    --out runs/fm-pre-control --steps 8500 --batch-size 64 --lr 5e-4 --warmup-steps 200
    --max-seconds 8100 --ckpt-every 250 --val-every 250 --log-every 50 --precision auto
    --threads 1 --seed 1
  stage2_resumed: >-
    the same command with --steps 9300 --max-seconds 9000, plus
    --release baselines/fm-pre-control --release-dtype bf16
