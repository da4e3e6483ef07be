//! Discovery by name through KRIGOPT_PLUGIN_PATH, and `list_plugins`. A separate test binary
//! with one test, because it sets an environment variable for the whole process.

mod common;

use krigopt_evaluators::plugin::{self, PluginError};

#[test]
fn discovery_by_name_and_listing() {
    let src = common::testfns_cdylib(false);
    let a = common::scratch_dir("disc-a");
    let b = common::scratch_dir("disc-b");
    // `libkrigopt_NAME.so` is preferred over `libNAME.so`, and earlier directories win.
    std::fs::copy(&src, a.join("libtf.so")).unwrap();
    std::fs::copy(&src, b.join("libkrigopt_tf.so")).unwrap();
    std::fs::copy(&src, b.join("libtf.so")).unwrap();
    std::fs::copy(&src, b.join("libkrigopt_other.so")).unwrap();
    std::fs::write(b.join("libbroken.so"), b"not a library").unwrap();
    let path = std::env::join_paths([&a, &b]).unwrap();
    // The only test in this binary, so nothing else reads the environment concurrently.
    std::env::set_var(plugin::PLUGIN_PATH_ENV, &path);

    let dirs = plugin::search_dirs();
    assert_eq!(dirs[0], a);
    assert_eq!(dirs[1], b);
    let exe_dir = std::env::current_exe()
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    assert_eq!(dirs[2], exe_dir);
    assert_eq!(dirs[3], exe_dir.parent().unwrap().join("lib/krigopt"));

    assert_eq!(
        plugin::find_plugin("tf").unwrap(),
        a.join("libtf.so").canonicalize().unwrap()
    );
    assert_eq!(
        plugin::find_plugin("other").unwrap(),
        b.join("libkrigopt_other.so").canonicalize().unwrap()
    );
    let lib = plugin::open("other").unwrap();
    assert_eq!(lib.info().name, "testfns");

    let e = plugin::find_plugin("absent").unwrap_err();
    assert!(matches!(e, PluginError::NotFound { .. }));
    let msg = e.to_string();
    for d in &dirs {
        assert!(
            msg.contains(&d.display().to_string()),
            "{msg} lacks {}",
            d.display()
        );
    }
    assert!(
        msg.contains("libkrigopt_absent.so and libabsent.so"),
        "{msg}"
    );

    let listing = plugin::list_plugins();
    let find = |file: &std::path::Path| {
        listing
            .iter()
            .find(|l| l.path == file.canonicalize().unwrap())
            .unwrap_or_else(|| panic!("{} not listed in {listing:#?}", file.display()))
    };
    let first = find(&a.join("libtf.so"));
    assert_eq!(first.name, "tf");
    assert!(first.shadowed_by.is_none());
    assert_eq!(first.info.as_ref().unwrap().name, "testfns");
    let shadowed = find(&b.join("libkrigopt_tf.so"));
    assert_eq!(shadowed.shadowed_by.as_deref(), Some(first.path.as_path()));
    let broken = find(&b.join("libbroken.so"));
    assert!(broken.info.is_err());
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}
