# UNOGrasp SFT (paper supplementary; spec §6). Keys: ours (docs/TRAINING.md) + TRL SFTConfig fields.
# 4 GPUs: accelerate launch --multi_gpu --num_processes 4 -m unograsp.cli train sft \
#   --config sft_qwen25vl_3b.yaml --deepspeed zero3.json
model_name_or_path: Qwen/Qwen2.5-VL-3B-Instruct
bench: data/unobench
setting: som                 # som or nlp (one model per setting, as in the paper)
train_split: train
style: none                  # SoM trace style; reads train_som_{style}.jsonl unless none
answer_only: false
min_pixels: 3136             # 4*28*28, the reasoners' default: same pixels in training and inference
max_pixels: 1003520          # 1280*28*28
point_frame: resized         # NLP: targets in the processor-resized frame, as qwen_hf reads them
freeze_vision: true          # model.model.visual.requires_grad_(False)
use_lora: false
eval_at_end: true
eval_split: val
eval_max_new_tokens: 1024
eval_batch_size: 8

output_dir: runs/sft_qwen25vl_3b_som
num_train_epochs: 2
learning_rate: 1.0e-5
per_device_train_batch_size: 4
gradient_accumulation_steps: 1
lr_scheduler_type: cosine
warmup_steps: 0.03           # transformers 5: a float < 1 is the warmup ratio
max_grad_norm: 1.0
weight_decay: 0.0
bf16: true                   # turned off automatically (with a note) on a CPU-only machine
max_length: 8192             # paper; truncation keeps the start, so image tokens survive (null: no truncation)
completion_only_loss: true   # loss on the assistant completion only
activation_checkpointing: true   # transformers 5.23+ name of gradient_checkpointing
activation_checkpointing_kwargs: {use_reentrant: false}
logging_steps: 10
save_strategy: steps
save_steps: 500
save_total_limit: 3
report_to: none
seed: 42
dataloader_num_workers: 4
