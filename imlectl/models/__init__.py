"""Networks: the temporal U-Net with FiLM conditioning and the cIMLE generator around it."""
