# The part detector: a DINOv3-style ViT-S/16 backbone (RoPE, 4 register tokens, layer scale)
# and a DETR head (learned queries with reference boxes, iterative box refinement), two
# classes (holdable, movable). Other sizes: model=detector_base, model=detector_large.
# A pretrained DINOv3/DINOv2 backbone: model.net.backbone.pretrained=/path/to/checkpoint.pth
name: detector
kind: detector
net:
  image_size: [512, 384]        # network input (W, H)
  backbone_image_size: null     # the ViT's input (W, H), multiples of the patch size; null: image_size
  backbone:
    size: small                 # small | base | large: (embed_dim, depth, heads) of vit.SIZES
    patch_size: 16
    ffn: mlp                    # mlp | swiglu (DINOv3 vits16plus, vith16plus, vit7b)
    ffn_ratio: 4.0
    n_storage_tokens: 4         # register tokens
    layerscale_init: 1.0e-5
    position: rope              # rope (DINOv3) | learned (DINOv2; pos_grid is its reference grid)
    rope_base: 100.0
    pos_grid: [37, 37]
    qkv_bias: true
    norm_eps: 1.0e-5            # DINOv2 checkpoints: 1.0e-6
    drop_path: 0.0
    pretrained: null            # local file of an official checkpoint; null: train from scratch
  head:
    d_model: 256
    nhead: 8
    enc_layers: 1
    dec_layers: 6
    ffn_dim: 1024
    num_queries: 100
    dropout: 0.0
    box_refine: true            # iterative box refinement (the convergence aid); false: fixed anchors
    query_selection: false      # two-stage: top-num_queries encoder proposals are the references
    proposal_size: 0.1          # proposals' anchor: the patch cell centre, this wide and high
    select_per_class: false     # query selection: the top num_queries/2 of each class
    spatial_prior: false        # conv stem at prior_stride: proposals on the fine level
    prior_width: 64             # the stem's widest conv channels
    prior_blocks: 0             # residual 3x3 blocks at the stem's last stride (receptive field)
    prior_stride: null          # the fine level's stride in input pixels; null: half the token's
  postprocess:                  # Detector.predict: top-k (query, class), threshold, class-wise NMS
    score_threshold: 0.3
    nms_iou: 0.7
    top_k: 100
    max_detections: 50
    hflip_tta: false            # test-time augmentation: the mirrored image's queries join in
loss:                           # SetCriterion: focal class + L1 + GIoU, per decoder layer
  weight_class: 2.0
  weight_bbox: 5.0
  weight_giou: 2.0
  focal_alpha: 0.25
  focal_gamma: 2.0
  aux: true                     # auxiliary losses on every decoder layer
  one_to_many_repeats: 1        # > 1: one-to-many auxiliary matching (targets repeated k times)
  one_to_many_weight: 1.0
  weight_proposals: 1.0         # encoder proposals' loss (with head.query_selection)
  proposal_assignment: hungarian  # hungarian (one-to-one) | dense (every token in a box's centre)
  dense_centre: 0.5             # dense: the central fraction of each box whose tokens learn it
  class_loss: focal             # decoder: focal | varifocal (IoU-aware targets: scores rank by fit)
  proposal_class_loss: focal    # encoder proposals: focal | varifocal
  varifocal_alpha: 0.75
  matcher: {cost_class: 2.0, cost_bbox: 5.0, cost_giou: 2.0}
optim:
  lr: 1.0e-4
  backbone_lr_scale: 1.0        # 0.1 when fine-tuning a pretrained backbone
  weight_decay: 1.0e-4
  scheduler: null               # null | cosine (per step, after warmup_steps)
  warmup_steps: 0
metrics:
  score_threshold: 0.01         # val/mAP is computed on detections scoring at least this
