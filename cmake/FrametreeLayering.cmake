# frametree_check_layering(): fails the configure step when a target links what its layer may
# not (docs/architecture.md). The rules follow every link, PRIVATE ones and those of imported
# targets included, so a dependency cannot slip in through a library in between.

# The names of every target and library that `target` links, transitively, aliases resolved.
function(_frametree_link_closure target out)
  set(seen "")
  set(todo "${target}")
  while(todo)
    list(POP_FRONT todo t)
    # $<LINK_ONLY:x> is still a link of x; other generator expressions carry no target names
    # that matter here.
    string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" t "${t}")
    if(t MATCHES "^\\$<" OR t STREQUAL "")
      continue()
    endif()
    if(TARGET ${t})
      get_target_property(aliased ${t} ALIASED_TARGET)
      if(aliased)
        set(t ${aliased})
      endif()
    endif()
    if(t IN_LIST seen)
      continue()
    endif()
    list(APPEND seen ${t})
    if(NOT TARGET ${t})
      continue()
    endif()
    get_target_property(type ${t} TYPE)
    get_target_property(imported ${t} IMPORTED)
    set(links "")
    get_target_property(interface_links ${t} INTERFACE_LINK_LIBRARIES)
    if(interface_links)
      list(APPEND links ${interface_links})
    endif()
    if(NOT imported AND NOT type STREQUAL "INTERFACE_LIBRARY")
      get_target_property(own_links ${t} LINK_LIBRARIES)
      if(own_links)
        list(APPEND links ${own_links})
      endif()
    endif()
    list(APPEND todo ${links})
  endwhile()
  list(REMOVE_ITEM seen ${target})
  set(${out} "${seen}" PARENT_SCOPE)
endfunction()

# Fails when `target` reaches a link whose name matches `forbidden`.
function(_frametree_forbid target forbidden reason)
  if(NOT TARGET ${target})
    message(FATAL_ERROR "layering: the rule for '${target}' names no target (renamed? update "
                        "cmake/FrametreeLayering.cmake)")
  endif()
  _frametree_link_closure(${target} links)
  foreach(link IN LISTS links)
    if(link MATCHES "${forbidden}")
      message(FATAL_ERROR "layering: ${target} links ${link}: ${reason}")
    endif()
  endforeach()
endfunction()

function(frametree_check_layering)
  set(transport "(gRPC::|protobuf::|grpc|protobuf|frametree_proto|frametree_etcd_proto)")
  set(above_core "^(frametree_wire|frametree_client|frametree_server_lib|frametree_watch_hub|frametree_store.*)$")
  _frametree_forbid(frametree_math "^frametree_tree$"
    "the math knows nothing of the tree")
  foreach(core frametree_math frametree_tree)
    _frametree_forbid(${core} "${transport}" "the core knows nothing of gRPC or Protobuf")
    _frametree_forbid(${core} "${above_core}" "the core depends on no layer above it")
  endforeach()
  _frametree_forbid(frametree_wire "^(frametree_server_lib|frametree_client|frametree_watch_hub|frametree_store.*)$"
    "the wire library converts between Protobuf and the core only")
  _frametree_forbid(frametree_client "^(frametree_server_lib|frametree_watch_hub|frametree_store.*)$"
    "what users link never carries the server")
  # The Python package's extensions (python/): frametree.core is the core alone.
  if(TARGET frametree_py_core)
    _frametree_forbid(frametree_py_core "${transport}" "frametree.core is the core: no gRPC or Protobuf")
    _frametree_forbid(frametree_py_core "${above_core}" "frametree.core is the core alone")
    _frametree_forbid(frametree_py_mirror "^(frametree_server_lib|frametree_watch_hub|frametree_store.*)$"
      "what users link never carries the server")
  endif()
endfunction()
