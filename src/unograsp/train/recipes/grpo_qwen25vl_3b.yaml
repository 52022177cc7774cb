# UNOGrasp GRPO (paper supplementary; spec §6), started from the SFT model.
# Keys: ours (docs/TRAINING.md) + TRL GRPOConfig fields.
# 4 GPUs: accelerate launch --multi_gpu --num_processes 4 -m unograsp.cli train grpo \
#   --config grpo_qwen25vl_3b.yaml --deepspeed zero2.json
model_name_or_path: runs/sft_qwen25vl_3b_som
bench: data/unobench
setting: som
train_split: train
style: none
min_pixels: 3136
max_pixels: 1003520
point_frame: resized
freeze_vision: true
use_lora: false
reward_protocol: official    # rewards parse like `unograsp eval --protocol official`
eval_at_end: true
eval_split: val
eval_max_new_tokens: 1024
eval_batch_size: 8

output_dir: runs/grpo_qwen25vl_3b_som
num_train_epochs: 1
learning_rate: 1.0e-6        # not in the paper's table; TRL's GRPO default, set explicitly
per_device_train_batch_size: 8   # completions per device (2 prompts x 4 generations)
gradient_accumulation_steps: 2
num_generations: 4           # group size
max_completion_length: 512
beta: 0.04                   # KL coefficient (TRL's default is 0.0)
loss_type: grpo              # TRL's default is dapo
temperature: 1.0
top_p: 0.9
reward_weights: [1.0, 1.0]   # [l_fmt, l_task]: format reward, set-IoU task reward
lr_scheduler_type: cosine
warmup_steps: 0.03
max_grad_norm: 1.0
bf16: true
activation_checkpointing: true   # transformers 5.23+ name of gradient_checkpointing
activation_checkpointing_kwargs: {use_reentrant: false}
logging_steps: 10
log_completions: false
save_strategy: steps
save_steps: 200
save_total_limit: 3
report_to: none
seed: 42
