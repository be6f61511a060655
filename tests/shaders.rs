//! Every `shaders/*.wgsl` parses and validates with naga (through `wgpu::naga`),
//! without a GPU: a syntax or type error fails here with the file named.

use wgpu::naga;

/// A validator with what the kernels may use: subgroup operations in compute
/// shaders (only the subgroup kernels, launched where the device offers them).
fn validator() -> naga::valid::Validator {
    let mut v = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default() | naga::valid::Capabilities::SUBGROUP,
    );
    v.subgroup_stages(naga::valid::ShaderStages::COMPUTE).subgroup_operations(naga::valid::SubgroupOperationSet::all());
    v
}

/// Every module a launcher compiles parses and validates, and every file in
/// `shaders/` is part of one (a file may be a module or a part of one: a
/// shared body with one of several tails).
#[test]
fn every_shader_parses_and_validates() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders");
    let mut sources: Vec<&str> = halflow::kernels::ENTRIES.iter().flat_map(|m| m.iter()).map(|e| e.source).collect();
    sources.sort();
    sources.dedup();
    for source in &sources {
        let first = source.lines().next().unwrap_or_default();
        let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{first}: {}", e.emit_to_string(source)));
        validator().validate(&module).unwrap_or_else(|e| panic!("{first}: {e:?}"));
    }
    let mut files = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(sources.iter().any(|s| s.contains(&text)), "{}: not part of any launcher's module", path.display());
        files += 1;
    }
    assert!(files >= 9, "no shaders found in {dir}");
}

/// The host↔shader interface has one source of truth: each launcher's
/// [`ShaderEntry`](halflow::gpu::ShaderEntry) is compared with what naga
/// reflects from the WGSL: storage and texture bindings (group 0, binding i,
/// name, access) in order, the params uniform right after them with the same
/// members at the same offsets and sizes, and the workgroup size (`WG`, an
/// override without default that only the launcher sets; or a literal the
/// launcher knows).
#[test]
fn every_launcher_matches_its_shader_interface() {
    use halflow::gpu::Access;
    assert!(halflow::kernels::ENTRIES.len() >= 9);
    for e in halflow::kernels::ENTRIES.iter().flat_map(|m| m.iter()) {
        let at = format!("{}.wgsl:{}", e.shader, e.entry);
        let module = naga::front::wgsl::parse_str(e.source).unwrap_or_else(|err| panic!("{at}: {err}"));
        let info = validator().validate(&module).unwrap_or_else(|err| panic!("{at}: {err:?}"));
        let index = module.entry_points.iter().position(|p| p.name == e.entry).unwrap_or_else(|| panic!("{at}: no such entry"));
        let used = info.get_entry_point(index);
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();

        let mut storage = Vec::new();
        let mut uniform = None;
        for (handle, var) in module.global_variables.iter() {
            let Some(binding) = &var.binding else { continue };
            if used[handle].is_empty() {
                continue;
            }
            assert_eq!(binding.group, 0, "{at}: {:?} not in group 0", var.name);
            match var.space {
                naga::AddressSpace::Storage { access } => {
                    let access = if access.contains(naga::StorageAccess::STORE) { Access::ReadWrite } else { Access::Read };
                    storage.push((binding.binding, var.name.clone().unwrap_or_default(), access));
                }
                naga::AddressSpace::Uniform => uniform = Some((binding.binding, var.ty)),
                naga::AddressSpace::Handle => {
                    // A flat texture: a sampled 2-D float texture, read with textureLoad.
                    let flat = matches!(
                        module.types[var.ty].inner,
                        naga::TypeInner::Image {
                            dim: naga::ImageDimension::D2,
                            arrayed: false,
                            class: naga::ImageClass::Sampled { kind: naga::ScalarKind::Float, multi: false },
                        }
                    );
                    assert!(flat, "{at}: {:?} is not a texture_2d<f32>", var.name);
                    storage.push((binding.binding, var.name.clone().unwrap_or_default(), Access::Texture));
                }
                other => panic!("{at}: unexpected binding space {other:?}"),
            }
        }
        storage.sort_by_key(|s| s.0);
        let want: Vec<(u32, String, Access)> =
            e.bindings.iter().enumerate().map(|(i, b)| (i as u32, b.name.to_string(), b.access)).collect();
        assert_eq!(storage, want, "{at}: storage and texture bindings (binding, name, access)");

        match uniform {
            None => assert!(e.params.is_empty(), "{at}: the launcher passes params the shader has no uniform for"),
            Some((binding, ty)) => {
                assert_eq!(binding, e.bindings.len() as u32, "{at}: params binding");
                let naga::TypeInner::Struct { members, .. } = &module.types[ty].inner else {
                    panic!("{at}: params not a struct")
                };
                let got: Vec<(String, usize, usize)> = members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize, layouter[m.ty].size as usize))
                    .collect();
                let want: Vec<(String, usize, usize)> = e.params.iter().map(|&(n, o, s)| (n.to_string(), o, s)).collect();
                assert_eq!(got, want, "{at}: params layout (member, offset, size)");
            }
        }

        let point = &module.entry_points[index];
        let wg = module.overrides.iter().find(|(_, o)| o.name.as_deref() == Some("WG"));
        match e.workgroup {
            Some(_) => {
                let (handle, over) = wg.unwrap_or_else(|| panic!("{at}: launcher sets WG, the shader declares none"));
                assert!(over.init.is_none(), "{at}: WG has a default in the shader; the launcher must be its only source");
                let sized_by = point.workgroup_size_overrides.as_ref().and_then(|o| o[0]);
                let by_wg = sized_by
                    .is_some_and(|x| matches!(module.global_expressions[x], naga::Expression::Override(h) if h == handle));
                assert!(by_wg, "{at}: @workgroup_size is not WG");
            }
            None if point.workgroup_size_overrides.is_none() => {
                // A literal size: the launcher must know it (fps's one workgroup or subgroup per cloud).
                use halflow::kernels::fps::{FPS_WORKGROUP, SUBGROUP_LANES};
                let known = match e.shader {
                    "fps" => FPS_WORKGROUP,
                    "fps_subgroup" => SUBGROUP_LANES,
                    _ => panic!("{at}: a literal workgroup size the launcher does not name"),
                };
                assert_eq!(point.workgroup_size, [known, 1, 1], "{at}");
            }
            None => assert!(wg.is_none(), "{at}: declares WG but the launcher does not set it"),
        }
    }
}
