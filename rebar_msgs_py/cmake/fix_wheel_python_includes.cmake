# The ROS 2 wheels on PyPI were built in a manylinux container; the CMake targets they
# export name that container's Python and NumPy include directories
# (/opt/python/cp311-cp311/...), which do not exist here, and CMake refuses to generate
# with a missing INTERFACE_INCLUDE_DIRECTORIES entry. rebar_fix_python_include_dirs()
# maps each such missing directory onto the include directory of the Python (or NumPy)
# that builds this package, and stops with an error naming any other missing path.
# On a ROS 2 install from apt every path exists and nothing changes.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

function(rebar_fix_python_include_dirs)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_fixed "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(EXISTS "${_dir}" OR _dir MATCHES "^\\$<" OR NOT _dir MATCHES "^/opt/python/")
        list(APPEND _fixed "${_dir}")
      elseif(_dir MATCHES "/numpy/(_core/)?include$")
        list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
        set(_changed TRUE)
      elseif(_dir MATCHES "/include/python[0-9.]+$")
        list(APPEND _fixed ${Python3_INCLUDE_DIRS})
        set(_changed TRUE)
      else()
        message(FATAL_ERROR "rebar_msgs_py: ${_target} names the missing directory ${_dir}, "
                            "which is neither a Python nor a NumPy include directory")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _fixed)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
      message(STATUS "rebar_msgs_py: ${_target}: wheel include dirs mapped to this Python's")
    endif()
  endforeach()
endfunction()
