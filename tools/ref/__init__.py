"""PyTorch / torchvision reference modules that ssgd is proven against, and their checks."""
