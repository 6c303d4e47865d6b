name: dpi
