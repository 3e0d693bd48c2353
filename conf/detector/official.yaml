# The authors' released detector (vitacman.models.detector.official): DINOv3 ViT-L/16 through
# 2x2 windows and a global view, a Plain-DETR head; their two files, as their README loads them.
#   vitacman-infer detector=official detector.checkpoint=/local/vitl16_detr.pth \
#       detector.backbone_checkpoint=/local/dinov3_vitl16_pretrain_lvd1689m-8aa4cbdd.pth
name: official
checkpoint: null            # vitl16_detr.pth: a flat dict of the wrapper's detector.* keys
backbone_checkpoint: null   # the DINOv3 ViT-L/16 (LVD-1689M) backbone file
device: cpu
score_threshold: 0.1        # their demo's post-processing
nms_iou: 0.8
architecture: null          # {field: value} of OfficialConfig other than the release's (a smaller net)
