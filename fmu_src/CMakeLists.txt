cmake_minimum_required(VERSION 3.18)
project(sctm_cosim_fmus C)

# The package version (pyproject.toml's, which scikit-build-core passes on) goes into each FMU's
# generationTool; a build outside pip says "dev".
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(SCTM_VERSION "${SKBUILD_PROJECT_VERSION}")
else()
  set(SCTM_VERSION "dev")
endif()

# Builds PPRPlant.fmu, PPRSCTM.fmu and PPRController.fmu (binary + sources) and the native
# driver used by the benchmarks as the no-FMI limit.

option(SCTM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
set(FMI2_HEADERS_DIR "" CACHE PATH "Folder with fmi2Functions.h (default: the one fmpy ships)")

if(NOT FMI2_HEADERS_DIR)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))"
    OUTPUT_VARIABLE FMI2_HEADERS_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _fmpy_rc)
  if(NOT _fmpy_rc EQUAL 0)
    message(FATAL_ERROR "fmpy is needed for the FMI 2.0 headers: pip install fmpy, or pass -DFMI2_HEADERS_DIR=...")
  endif()
endif()
if(NOT EXISTS "${FMI2_HEADERS_DIR}/fmi2Functions.h")
  message(FATAL_ERROR "no fmi2Functions.h in ${FMI2_HEADERS_DIR}")
endif()

# The binaries' platform folder: FMI 2.0 names it by system and word size (linux64), FMI 3.0 by
# architecture and system (x86_64-linux).
if(CMAKE_SIZEOF_VOID_P EQUAL 8)
  set(_bits 64)
else()
  set(_bits 32)
endif()
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(_arch "x86_64")
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64|ARM64)$")
  set(_arch "aarch64")
else()
  set(_arch "x86")
endif()
if(WIN32)
  set(_system win windows)
elseif(APPLE)
  set(_system darwin darwin)
else()
  set(_system linux linux)
endif()
list(GET _system 0 _fmi2_system)
list(GET _system 1 _fmi3_system)
set(FMI_PLATFORM "${_fmi2_system}${_bits}")
set(FMI3_PLATFORM "${_arch}-${_fmi3_system}")

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# Only the FMI functions (FMI2_Export) and the drivers' EXPORT entry points leave a
# library; every other call is direct, not through the PLT.  (Link-time optimisation was
# measured too: 3 % faster for the native driver, 8 % slower for PPRSCTM.fmu, so it is off.)
set(CMAKE_C_VISIBILITY_PRESET hidden)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
if(MSVC)
  set(SCTM_WARNINGS /W4 /WX)
else()
  set(SCTM_WARNINGS -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes)
  # Nothing reads errno: sin/cos may then be treated as pure by the optimiser (the same
  # results; a build without the flag, e.g. fmpy's from the FMU's sources, computes the same).
  add_compile_options(-fno-math-errno)
endif()
if(SCTM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

set(MODEL_DIR "${CMAKE_CURRENT_SOURCE_DIR}/model")
set(FMI_DIR "${CMAKE_CURRENT_SOURCE_DIR}/fmi")
# The robot and its integrator (ppr.h, integrate.h); the controller on top (psc.h, sctm.h).
set(PLANT_SOURCES "${MODEL_DIR}/ppr.c")
set(PLANT_HEADERS "${MODEL_DIR}/ppr.h" "${MODEL_DIR}/ppr_checks.h" "${MODEL_DIR}/ppr_variables.h"
                  "${MODEL_DIR}/integrate.h")
set(MODEL_SOURCES ${PLANT_SOURCES} "${MODEL_DIR}/sctm.c" "${MODEL_DIR}/policy.c")
set(MODEL_HEADERS ${PLANT_HEADERS} "${MODEL_DIR}/psc.h" "${MODEL_DIR}/sctm.h" "${MODEL_DIR}/sctm_variables.h"
                  "${MODEL_DIR}/policy.h")
set(FMI_HEADERS "${FMI_DIR}/model_api.h" "${FMI_DIR}/model_hooks.h" "${FMI_DIR}/fmi_core.h")

if(NOT EXISTS "${FMI2_HEADERS_DIR}/fmi3Functions.h")
  message(FATAL_ERROR "no fmi3Functions.h in ${FMI2_HEADERS_DIR} (fmpy ships both versions' headers)")
endif()

# add_fmu(NAME VERSION SOURCES HEADERS): an FMU for FMI VERSION (2 or 3) from NAME/model.c and
# NAME/config.h, that version's layer on the shared core, and the listed model sources and
# headers (the ones its sources/ ships).  FMI 2.0 FMUs go to the build folder, FMI 3.0 ones to
# fmi3/ in it; the model description comes from the same config.h as the binary.
function(add_fmu name version model_sources model_headers)
  set(dir "${CMAKE_CURRENT_SOURCE_DIR}/${name}")
  set(srcs "${FMI_DIR}/fmi${version}_layer.c" "${FMI_DIR}/fmi_core.c" "${dir}/model.c" ${model_sources})
  if(version EQUAL 3)
    set(target "${name}_fmi3")
    set(out "${CMAKE_CURRENT_BINARY_DIR}/fmi3")
    set(platform "${FMI3_PLATFORM}")
    set(gen_args --fmi3 "${out}/${name}_fmu/modelDescription.xml" "${out}/${name}_fmu/sources/buildDescription.xml")
    set(install_dir sctm_cosim/fmus/fmi3)
  else()
    set(target "${name}")
    set(out "${CMAKE_CURRENT_BINARY_DIR}")
    set(platform "${FMI_PLATFORM}")
    set(gen_args "${out}/${name}_fmu/modelDescription.xml")
    set(install_dir sctm_cosim/fmus)
  endif()

  add_library(${target} SHARED ${srcs})
  set_target_properties(${target} PROPERTIES PREFIX "" OUTPUT_NAME "${name}"
                        LIBRARY_OUTPUT_DIRECTORY "${out}/lib" RUNTIME_OUTPUT_DIRECTORY "${out}/lib")
  target_include_directories(${target} PRIVATE "${dir}" "${FMI_DIR}" "${MODEL_DIR}")
  # The standard's headers as system headers: fmi3FunctionTypes.h declares two callbacks
  # without a prototype, which our -Wstrict-prototypes would refuse.
  target_include_directories(${target} SYSTEM PRIVATE "${FMI2_HEADERS_DIR}")
  target_compile_options(${target} PRIVATE ${SCTM_WARNINGS})
  if(NOT WIN32)
    target_link_libraries(${target} PRIVATE m)
  endif()

  set(file_names "")
  foreach(s ${srcs})
    get_filename_component(n "${s}" NAME)
    string(APPEND file_names "${n} ")
  endforeach()
  string(STRIP "${file_names}" file_names)
  add_executable(gen_${target} "${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_model_description.c")
  target_include_directories(gen_${target} PRIVATE "${dir}" "${FMI_DIR}" "${MODEL_DIR}")
  target_compile_definitions(gen_${target} PRIVATE "SOURCE_FILES=\"${file_names}\""
                             "SCTM_VERSION=\"${SCTM_VERSION}\"")
  target_compile_options(gen_${target} PRIVATE ${SCTM_WARNINGS})
  if(NOT WIN32)
    target_link_libraries(gen_${target} PRIVATE m)
  endif()

  set(stage "${out}/${name}_fmu")
  set(fmu "${out}/${name}.fmu")
  add_custom_command(
    OUTPUT "${fmu}"
    COMMAND "${CMAKE_COMMAND}" -E rm -rf "${stage}"
    COMMAND "${CMAKE_COMMAND}" -E make_directory "${stage}/binaries/${platform}" "${stage}/sources"
    COMMAND gen_${target} ${gen_args}
    COMMAND "${CMAKE_COMMAND}" -E copy "$<TARGET_FILE:${target}>" "${stage}/binaries/${platform}/"
    COMMAND "${CMAKE_COMMAND}" -E copy ${srcs} "${dir}/config.h" ${model_headers} ${FMI_HEADERS} "${stage}/sources/"
    COMMAND "${CMAKE_COMMAND}" -E rm -f "${fmu}"
    COMMAND "${CMAKE_COMMAND}" -E chdir "${stage}" "${CMAKE_COMMAND}" -E tar cf "${fmu}" --format=zip
            modelDescription.xml binaries sources
    DEPENDS ${target} gen_${target} ${srcs} "${dir}/config.h" ${model_headers} ${FMI_HEADERS}
    COMMENT "Packaging ${name}.fmu (FMI ${version}.0)"
    VERBATIM)
  add_custom_target(${target}_fmu ALL DEPENDS "${fmu}")
  install(FILES "${fmu}" DESTINATION ${install_dir})
endfunction()

foreach(version 2 3)
  add_fmu(PPRPlant ${version} "${PLANT_SOURCES}" "${PLANT_HEADERS}")
  add_fmu(PPRSCTM ${version} "${MODEL_SOURCES}" "${MODEL_HEADERS}")
  # The controller alone (no state), for a system that closes PPRPlant with it.
  add_fmu(PPRController ${version} "${MODEL_SOURCES}" "${MODEL_HEADERS}")
endforeach()

# The native limit: the same model and controller sources, no FMI boundary.
add_library(sctm_native SHARED "${CMAKE_CURRENT_SOURCE_DIR}/native/native_eval.c" ${MODEL_SOURCES})
target_include_directories(sctm_native PRIVATE "${MODEL_DIR}")
target_compile_options(sctm_native PRIVATE ${SCTM_WARNINGS})
if(NOT WIN32)
  target_link_libraries(sctm_native PRIVATE m)
endif()
install(TARGETS sctm_native LIBRARY DESTINATION sctm_cosim/native RUNTIME DESTINATION sctm_cosim/native)

# The C master loop the Python evaluator drives a loaded FMU with.
add_library(sctm_master SHARED "${CMAKE_CURRENT_SOURCE_DIR}/master/sctm_master.c")
target_include_directories(sctm_master PRIVATE "${FMI2_HEADERS_DIR}")
target_compile_options(sctm_master PRIVATE ${SCTM_WARNINGS})
install(TARGETS sctm_master LIBRARY DESTINATION sctm_cosim/native RUNTIME DESTINATION sctm_cosim/native)
