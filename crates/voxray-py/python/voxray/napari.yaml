name: voxray
display_name: voxray
contributions:
  commands:
    - id: voxray.get_reader
      python_name: voxray._napari:get_reader
      title: Open a volume with voxray
  readers:
    - command: voxray.get_reader
      accepts_directories: true
      filename_patterns:
        - "*.nrrd"
        - "*.nhdr"
        - "*.nii"
        - "*.nii.gz"
        - "*.hdr"
        - "*.img"
        - "*.mha"
        - "*.mhd"
        - "*.dcm"
        - "*.tif"
        - "*.tiff"
        - "*.vtk"
        - "*.vti"
        - "*.pvm"
        - "*.zarr"
        - "*.ome.zarr"
        - "*"
