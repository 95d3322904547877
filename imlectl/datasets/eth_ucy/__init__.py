"""ETH/UCY pedestrian navigation data: raw files, trajdata windows, augmentation and CBF/CLF labels.

Modules: `source` (URLs, checksums, scenes), `raw` (the raw-eth-ucy artifact and row checks), `config`
(presets nav-h20/h40/h80 and PrepareConfig), `extract` (trajdata UnifiedDataset -> windows), `augment`,
`labels`, `prepare` (the eth-ucy-windows artifact), `summary` (what `data inspect` shows).
trajdata is imported only inside `extract.open_dataset` (optional extra `eth`).
"""
