//! The template folder: one folder a template, `NAME/`, holding the planner's
//! template file of each camera (`left.json`, `right.json`, pixels), the
//! triangulated one (`root.json`, metres in the root frame) and `meta.json`
//! (the stereo and board metadata). Every file is version 1 and reads with
//! `mimic plan`. A template is written whole into a hidden folder and renamed
//! into place, so that a crash leaves the old template or the new, never half;
//! a folder that does not read is reported and skipped, never fatal.

use std::path::{Path, PathBuf};

use crate::files::{Template, TemplateFile};

/// A template learnt by the daemon: the same demonstration seen by both cameras.
#[derive(Clone, Debug, PartialEq)]
pub struct Learnt {
    pub name: String,
    /// The board cell the demonstration was taught in, when it was.
    pub cell: Option<usize>,
    pub left: Template<2>,
    pub right: Template<2>,
    /// Both paths triangulated index by index, with the features both cameras saw.
    pub root: Template<3>,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    version: u64,
    kind: String,
    name: String,
    cell: Option<usize>,
    files: Vec<String>,
}

const KIND: &str = "mimic-stereo-template";
const FILES: [&str; 3] = ["left.json", "right.json", "root.json"];

/// A name is a file name on every system: ASCII letters, digits, `_` and `-`, 1 to 64.
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        && name.as_bytes()[0].is_ascii_alphanumeric();
    if ok {
        Ok(())
    } else {
        Err(format!("{name:?} is not a template name: 1 to 64 ASCII letters, digits, _ or -, starting with a letter or digit"))
    }
}

pub struct Store {
    pub dir: PathBuf,
}

impl Store {
    /// Opens (and creates) the folder.
    pub fn open(dir: &Path) -> Result<Store, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create the template folder: {e}", dir.display()))?;
        Ok(Store { dir: dir.to_path_buf() })
    }

    /// Every template that reads, and for each folder that does not, why.
    pub fn load(&self) -> (Vec<Learnt>, Vec<String>) {
        let (mut good, mut bad) = (Vec::new(), Vec::new());
        let entries = match std::fs::read_dir(&self.dir) {
            Ok(e) => e,
            Err(e) => return (good, vec![format!("{}: {e}", self.dir.display())]),
        };
        let mut names: Vec<String> = entries.filter_map(|e| e.ok()).filter_map(|e| e.file_name().into_string().ok()).collect();
        names.sort();
        let mut restored = Vec::new();
        for name in &names {
            // a replacement interrupted between its two renames: the old one goes back
            if let Some(old) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".old")) {
                if !self.dir.join(old).exists() && std::fs::rename(self.dir.join(name), self.dir.join(old)).is_ok() {
                    tracing::warn!("templates: {old} restored from an interrupted replacement");
                    restored.push(old.to_string());
                }
            }
        }
        names.extend(restored);
        for name in names.iter().filter(|n| !n.starts_with('.')) {
            match self.read(name) {
                Ok(t) => good.push(t),
                Err(e) => bad.push(format!("{}: {e}", self.dir.join(name).display())),
            }
        }
        good.sort_by(|a, b| a.name.cmp(&b.name));
        good.dedup_by(|a, b| a.name == b.name);
        (good, bad)
    }

    fn read(&self, name: &str) -> Result<Learnt, String> {
        let dir = self.dir.join(name);
        if !dir.is_dir() {
            return Err("not a template folder".into());
        }
        let text = |f: &str| std::fs::read_to_string(dir.join(f)).map_err(|e| format!("{f}: {e}"));
        let meta: Meta = serde_json::from_str(&text("meta.json")?).map_err(|e| format!("meta.json: {e}"))?;
        if meta.version != 1 || meta.kind != KIND {
            return Err(format!("meta.json: a {:?} of version {}, not a {KIND} of version 1", meta.kind, meta.version));
        }
        if meta.name != name {
            return Err(format!("meta.json names {:?}, the folder is {name:?}", meta.name));
        }
        let two = |f: &str| TemplateFile::parse(f, &text(f)?).and_then(|t| t.typed::<2>(f)).map_err(|e| e.to_string());
        let (left, right) = (two("left.json")?, two("right.json")?);
        let root = TemplateFile::parse("root.json", &text("root.json")?).and_then(|t| t.typed::<3>("root.json")).map_err(|e| e.to_string())?;
        if left.path.len() != right.path.len() || left.path.len() != root.path.len() {
            return Err(format!("the paths have {}, {} and {} points: one demonstration has one length", left.path.len(), right.path.len(), root.path.len()));
        }
        Ok(Learnt { name: meta.name, cell: meta.cell, left, right, root })
    }

    /// Writes `t` whole, replacing a template of the same name.
    pub fn save(&self, t: &Learnt) -> Result<PathBuf, String> {
        check_name(&t.name)?;
        let fail = |e: std::io::Error| format!("{}: cannot write template {}: {e}", self.dir.display(), t.name);
        let partial = self.dir.join(format!(".{}.partial", t.name));
        let old = self.dir.join(format!(".{}.old", t.name));
        let target = self.dir.join(&t.name);
        let _ = std::fs::remove_dir_all(&partial);
        std::fs::create_dir(&partial).map_err(fail)?;
        let meta = Meta { version: 1, kind: KIND.into(), name: t.name.clone(), cell: t.cell, files: FILES.map(String::from).to_vec() };
        let meta = serde_json::to_string_pretty(&meta).map_err(|e| e.to_string())? + "\n";
        let written = (|| {
            for (file, body) in [("left.json", t.left.to_json()), ("right.json", t.right.to_json()), ("root.json", t.root.to_json()), ("meta.json", meta)] {
                write_synced(&partial.join(file), &body)?;
            }
            if target.exists() {
                let _ = std::fs::remove_dir_all(&old);
                std::fs::rename(&target, &old)?;
            }
            std::fs::rename(&partial, &target)?;
            let _ = std::fs::remove_dir_all(&old);
            std::fs::File::open(&self.dir)?.sync_all()
        })();
        if written.is_err() {
            let _ = std::fs::remove_dir_all(&partial);
        }
        written.map_err(fail)?;
        Ok(target)
    }

    /// Removes a template's folder; false when there was none.
    pub fn forget(&self, name: &str) -> Result<bool, String> {
        check_name(name)?;
        let dir = self.dir.join(name);
        if !dir.exists() {
            return Ok(false);
        }
        std::fs::remove_dir_all(&dir).map_err(|e| format!("{}: cannot remove: {e}", dir.display()))?;
        Ok(true)
    }
}

fn write_synced(path: &Path, body: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::fs::File::create(path)?;
    f.write_all(body.as_bytes())?;
    f.sync_all()
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::files::Timing;
    use crate::plan::{Feature, Point, Units};

    pub fn learnt(name: &str) -> Learnt {
        let two = |dx: f64| Template {
            name: name.into(),
            units: Units::Px,
            frame: Some("left".into()),
            timing: Timing::Dt(0.05),
            path: vec![Point::<2>::new(1.0 + dx, 2.0), Point::<2>::new(3.0 + dx, 4.0)],
            features: vec![Feature { name: "c0".into(), pos: Point::<2>::new(5.0, 6.0) }],
        };
        let root = Template {
            name: name.into(),
            units: Units::M,
            frame: Some("root".into()),
            timing: Timing::Dt(0.05),
            path: vec![Point::<3>::new(-0.3, 0.0, 0.1), Point::<3>::new(-0.3, 0.01, 0.1)],
            features: vec![],
        };
        Learnt { name: name.into(), cell: Some(4), left: two(0.0), right: two(-20.0), root }
    }

    #[test]
    fn templates_survive_a_restart_and_broken_folders_are_skipped_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.save(&learnt("circle")).unwrap();
        store.save(&learnt("circle")).unwrap();
        store.save(&learnt("wave")).unwrap();
        std::fs::create_dir(dir.path().join("junk")).unwrap();
        std::fs::create_dir(dir.path().join("cut")).unwrap();
        std::fs::write(dir.path().join("cut/meta.json"), "{\"version\": 1, \"kind\": \"mimic-stereo-template\", \"name\": \"cut\"").unwrap();
        std::fs::write(dir.path().join("stray.txt"), "hello").unwrap();
        let (good, bad) = Store::open(dir.path()).unwrap().load();
        assert_eq!(good, vec![learnt("circle"), learnt("wave")]);
        assert_eq!(bad.len(), 3, "{bad:?}");
        assert!(bad.iter().any(|b| b.contains("cut") && b.contains("meta.json")), "{bad:?}");
        assert!(store.forget("wave").unwrap());
        assert!(!store.forget("wave").unwrap());
        assert_eq!(store.load().0, vec![learnt("circle")]);
    }

    #[test]
    fn an_interrupted_replacement_leaves_the_old_template() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.save(&learnt("circle")).unwrap();
        // as if stopped between the two renames of the next save
        std::fs::rename(dir.path().join("circle"), dir.path().join(".circle.old")).unwrap();
        std::fs::create_dir(dir.path().join(".circle.partial")).unwrap();
        assert_eq!(store.load().0, vec![learnt("circle")]);
    }

    #[test]
    fn names_are_plain_file_names() {
        for bad in ["", "../x", "a/b", ".hidden", "cïrcle", "a b", &"x".repeat(65)] {
            assert!(check_name(bad).is_err(), "{bad:?}");
        }
        assert!(check_name("circle_2-b").is_ok());
    }
}
