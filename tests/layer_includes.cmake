# Checks the include rules of docs/architecture.md: a source of src/LAYER may include the
# project headers of LAYER itself and of the layers listed for it below, nothing else. Run by
# ctest (test "layer_includes") as: cmake -DSRC=<repo>/src -P tests/layer_includes.cmake
# "fusedep/" is the generated version header, part of util.
set(allowed_util util fusedep)
set(allowed_image ${allowed_util} image)
set(allowed_color ${allowed_image} color)
set(allowed_print ${allowed_color} print)
set(allowed_control ${allowed_print} control)
# eval sits beside print: it scores images and writes reports, it knows no planner.
set(allowed_eval ${allowed_print} eval)
# learn scores its validation prints with eval's metrics.
set(allowed_learn ${allowed_control} eval learn)
# paint plans sliced toolpaths with the registry's planners; like run, it never includes learn.
# It labels its previews with eval's figure font.
set(allowed_paint ${allowed_control} eval paint)
# calib fits the nozzle and the materials to printed tests; it uses paint's nozzle in volumes.
set(allowed_calib ${allowed_control} eval paint calib)
# run takes planners from the registry: it never includes learn (and so never needs LibTorch).
set(allowed_run ${allowed_control} eval run)
set(allowed_cli ${allowed_control} learn eval paint calib run cli)

set(failures "")
foreach(layer util image color print control eval learn paint calib run cli)
  file(GLOB sources ${SRC}/${layer}/*.h ${SRC}/${layer}/*.cpp ${SRC}/${layer}/*.h.in)
  foreach(source IN LISTS sources)
    file(STRINGS ${source} includes REGEX "^[ \t]*#[ \t]*include[ \t]*\"")
    foreach(line IN LISTS includes)
      string(REGEX REPLACE "^[ \t]*#[ \t]*include[ \t]*\"([^\"]*)\".*" "\\1" header "${line}")
      string(REGEX MATCH "^[^/]+" dir "${header}")
      if(NOT header MATCHES "/")
        set(dir "")
      endif()
      list(FIND allowed_${layer} "${dir}" found)
      if(found EQUAL -1)
        file(RELATIVE_PATH rel ${SRC} ${source})
        string(APPEND failures "  src/${rel}: #include \"${header}\" (${layer} may include: ${allowed_${layer}})\n")
      endif()
    endforeach()
  endforeach()
endforeach()
if(failures)
  message(FATAL_ERROR "includes that break the layer rules (docs/architecture.md):\n${failures}")
endif()
message(STATUS "every include follows the layer rules")
